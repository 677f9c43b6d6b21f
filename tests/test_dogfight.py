"""The JSBSim dogfight: Gymnasium's checks, the paper's lock and end rules, reward terms, the expert."""

import copy
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pdo.envs  # noqa: F401  (registers pdo/Dogfight-v0)
from pdo.envs.dogfight.aircraft import controls_from_action
from pdo.envs.dogfight.env import DogfightEnv
from pdo.envs.dogfight.geometry import Engagement, Kinematics, geodetic_to_ned, ned_to_geodetic
from pdo.envs.dogfight.observation import OBSERVATION_NAMES
from pdo.envs.dogfight.pilots import straight_and_level
from pdo.envs.dogfight.recording import plot_trajectories, to_acmi


def _ic(north=0.0, east=0.0, alt=6000.0, heading=0.0, speed=250.0):
    return {"north_m": north, "east_m": east, "alt_m": alt, "heading_deg": heading, "speed_mps": speed}


def _first_step(red, blue, **kwargs):
    env = DogfightEnv(**kwargs)
    env.reset(seed=0, options={"red": red, "blue": blue})
    return env.step(np.zeros(4))


def test_gymnasium_env_checker_passes_with_determinism():
    check_env(DogfightEnv(), skip_render_check=True)
    assert gym.make("pdo/Dogfight-v0").unwrapped.observation_space.shape == (len(OBSERVATION_NAMES),)


def test_a_fresh_env_pickles_and_copies():
    for clone in (pickle.loads(pickle.dumps(DogfightEnv(lock_range_m=900.0))), copy.deepcopy(DogfightEnv())):
        obs, _ = clone.reset(seed=3)
        assert clone.observation_space.contains(obs)
    assert pickle.loads(pickle.dumps(DogfightEnv(lock_range_m=900.0))).lock_range_m == 900.0


@pytest.mark.parametrize("mode", ["shaped", "eval"])
def test_reward_terms_sum_to_the_reward(mode):
    env = DogfightEnv(reward_mode=mode, max_steps=200)
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    done = False
    while not done:
        _, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 4))
        assert reward == pytest.approx(info["reward_eval"] + info["reward_shaping"], abs=1e-12)
        assert info["eval_reward"] == info["reward_eval"]
        if mode == "eval":
            assert info["reward_shaping"] == 0.0
        done = terminated or truncated


def test_shaping_is_potential_based():
    """With shaping_gamma = 1 the shaping terms telescope to Phi(last) - Phi(first)."""
    env = DogfightEnv(shaping_gamma=1.0, max_steps=120)
    env.reset(seed=2, options={"red": _ic(), "blue": _ic(north=3000.0, heading=90.0)})
    first = env._phi(env.engagement)
    total, done = 0.0, False
    while not done:
        _, _, terminated, truncated, info = env.step(np.array([0.0, -0.05, 0.0, 0.0]))
        total += info["reward_shaping"]
        done = terminated or truncated
    last = 0.0 if terminated else env._phi(env.engagement)
    assert total == pytest.approx(last - first, abs=1e-9)


def test_red_500m_behind_blue_locks_it():
    _, reward, _, _, info = _first_step(_ic(), _ic(north=500.0), reward_mode="eval")
    assert info["red_locks_blue"] and not info["blue_locks_red"]
    assert reward == 1.0 and info["red_lock_count"] == 1


def test_no_lock_at_1500m_or_15_degrees_off_the_nose():
    _, _, _, _, far = _first_step(_ic(), _ic(north=1500.0))
    assert not far["red_locks_blue"]
    off = math.radians(15)
    _, _, _, _, aside = _first_step(_ic(), _ic(north=500 * math.cos(off), east=500 * math.sin(off)))
    assert not aside["red_locks_blue"] and aside["ata_deg"] > 10


def test_head_on_at_800m_both_lock():
    _, reward, _, _, info = _first_step(_ic(), _ic(north=800.0, heading=180.0), reward_mode="eval")
    assert info["red_locks_blue"] and info["blue_locks_red"] and reward == 0.0


def test_below_the_floor_ends_the_episode_with_the_penalty():
    _, reward, terminated, truncated, info = _first_step(_ic(alt=900.0), _ic(north=5000.0), reward_mode="eval")
    assert terminated and not truncated
    assert info["termination"] == "red_out_of_bounds" and reward == -1000.0
    assert info["descriptor"].shape == (2,)


@pytest.mark.parametrize("mode", ["shaped", "eval"])
def test_blue_leaving_the_arena_ends_the_episode_without_a_penalty_to_red(mode):
    _, reward, terminated, truncated, info = _first_step(_ic(), _ic(north=5000.0, alt=900.0), reward_mode=mode)
    assert terminated and not truncated and info["termination"] == "blue_out_of_bounds"
    assert info["eval_reward"] == 0.0 and not info["blue_locks_red"]
    assert reward == info["reward_shaping"] > -10  # shaping only (-Phi(start) at the end), no -1000


def test_both_leaving_in_one_step_is_red_out_of_bounds_penalised_once():
    _, reward, terminated, _, info = _first_step(_ic(alt=900.0), _ic(north=5000.0, alt=900.0), reward_mode="eval")
    assert terminated and info["termination"] == "red_out_of_bounds" and reward == -1000.0


def lowest_episode_return(env: DogfightEnv) -> float:
    """The lowest eval-reward episode return (docs/dogfight.md): each step pays at most
    -lock_reward (both locks in one step pay 0), blue's lock counts up to lock_limit + 1 steps
    (the step that exceeds the limit still pays), and red's exit may fall on that same step."""
    assert env.lock_counting == "cumulative"  # consecutive counting allows more locked steps
    locked_steps = min(env.lock_limit + 1, env.max_steps)
    return -abs(env.lock_reward) * locked_steps + min(0.0, env.out_of_bounds_penalty)


def test_the_lowest_episode_return_is_reached_by_a_lock_out_and_exit_in_one_step():
    """Blue 400 m behind red locks it from the first step; red, flying north at ~25 m per step,
    crosses the arena's edge on the step its locked count exceeds the limit of 5."""
    env = DogfightEnv(reward_mode="eval", lock_limit=5)
    edge = env.arena.half_width_m - 5.5 * 25.0
    env.reset(seed=0, options={"red": _ic(north=edge), "blue": _ic(north=edge - 400.0)})
    total, steps, done = 0.0, 0, False
    while not done:
        _, reward, terminated, truncated, info = env.step(np.zeros(4))
        total, steps, done = total + reward, steps + 1, terminated or truncated
    assert (steps, info["blue_lock_count"], info["termination"]) == (6, 6, "red_out_of_bounds")
    assert total == lowest_episode_return(env) == -1006.0


def test_the_dogfight_qd_offset_is_the_lowest_episode_return_of_the_eval_env():
    """Every dogfight archive counts each agent positively in the offset QD-score: the offset is
    the bound computed from the eval env's parameters, so a change of a default breaks this."""
    from pdo.config.loader import load_config

    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    checked = 0
    for path in sorted((root / "configs/dogfight").glob("*.yaml")):
        if path.name.startswith("_"):
            continue
        config = load_config(path)
        env = DogfightEnv(**(config.env.kwargs | config.env.eval_kwargs))
        assert env.reward_mode == "eval"
        assert config.archive.qd_offset == lowest_episode_return(env) == -2001.0, path.name
        checked += 1
    assert checked >= 7


@pytest.mark.parametrize("counting", ["cumulative", "consecutive"])
def test_lock_limit_ends_the_episode(counting):
    env = DogfightEnv(lock_limit=5, lock_counting=counting, reward_mode="eval")
    env.reset(seed=0, options={"red": _ic(), "blue": _ic(north=400.0, speed=250.0)})
    steps = 0
    for _ in range(1, 7):
        _, _, terminated, _, info = env.step(np.zeros(4))
        steps += 1
        if terminated:
            break
    assert terminated and steps == 6 and info["termination"] == "blue_locked_out"


def test_time_limit_truncates_and_reports_the_descriptor():
    env = DogfightEnv(max_steps=5)
    env.reset(seed=0, options={"red": _ic(), "blue": _ic(north=5000.0, heading=180.0)})
    actions = [np.array([0.0, 0.2, -0.4, 0.0]), np.array([0.0, 0.4, 0.8, 0.0])] * 2 + [np.array([0, 3.0, 0, 0])]
    for action in actions:
        _, _, terminated, truncated, info = env.step(action)
    assert truncated and not terminated and info["termination"] == "time_limit"
    np.testing.assert_allclose(info["descriptor"], [(0.2 + 0.4 + 0.2 + 0.4 + 1.0) / 5, (-0.4 + 0.8 - 0.4 + 0.8) / 5])


@pytest.mark.parametrize(
    "options",
    [{"red": {"north_m": 0}}, {"red": _ic() | {"speed_mps": 5.0}}, {"green": _ic()}, {"blue": "x"},
     {"red": _ic() | {"alt_m": float("nan")}}, {"red": _ic() | {"extra": 1}}],
)
def test_invalid_options_are_refused(options):
    with pytest.raises(ValueError):
        DogfightEnv().reset(seed=0, options=options)


def test_bad_actions_and_arguments_are_refused():
    env = DogfightEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="4 finite"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0]))
    with pytest.raises(ValueError, match="reward_mode"):
        DogfightEnv(reward_mode="dense")


@pytest.mark.parametrize("action", [
    np.array([0.0, np.inf, 0.0, 0.0], np.float32), [0.0, 0.0, np.nan, 0.0], np.zeros(5), np.zeros((1, 4)),
    np.zeros(4, np.float16) + np.float16(np.inf), "abcd", [0.0, 0.0, 0.0],
])
def test_an_action_that_is_not_four_finite_numbers_is_refused_and_changes_nothing(action):
    env = DogfightEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="4 finite"):
        env.step(action)
    after, _, _, _, _ = env.step(np.zeros(4))
    again = DogfightEnv()
    again.reset(seed=0)
    np.testing.assert_array_equal(after, again.step(np.zeros(4))[0])


@pytest.mark.parametrize("action", [np.array([0.3, -2.0, 0.7, 5.0], np.float32), [0.3, -2.0, 0.7, 5.0],
                                    np.array([0.3, -2.0, 0.7, 5.0]), np.array([0, -2, 1, 5])])
def test_every_form_of_an_action_steps_as_its_float64_values_clipped(action):
    env, reference = DogfightEnv(), DogfightEnv()
    env.reset(seed=0)
    reference.reset(seed=0)
    values = np.clip(np.asarray(action, np.float64), -1.0, 1.0)
    np.testing.assert_array_equal(env.step(action)[0], reference.step(values)[0])


def test_expert_chases_and_locks_a_straight_and_level_red_without_crashing():
    env = DogfightEnv(reward_mode="eval", lock_limit=10**6, max_steps=900, half_width_m=100_000.0)
    behind = -2500 * math.sqrt(0.5)  # 2.5 km behind red, 30 degrees off its heading, 500 m lower
    env.reset(seed=4, options={"red": _ic(heading=45.0), "blue": _ic(behind, behind, alt=5500.0, heading=75.0)})
    pilot, rng = straight_and_level(6000.0), np.random.default_rng(0)
    blue_locks, done, lowest = 0, False, 1e9
    while not done:
        _, _, terminated, truncated, info = env.step(pilot(env.kinematics()[0], rng))
        blue_locks += info["blue_locks_red"]
        lowest = min(lowest, env.kinematics()[1].altitude)
        done = terminated or truncated
    assert truncated and info["termination"] == "time_limit"
    assert blue_locks > 300, blue_locks  # a third of the episode on red's tail
    assert lowest > 1500


def test_seeded_episodes_are_reproducible():
    def run(seed):
        env = DogfightEnv()
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        trace = [obs]
        for _ in range(30):
            trace.append(env.step(rng.uniform(-1, 1, 4))[0])
        return np.array(trace)

    np.testing.assert_array_equal(run(7), run(7))
    assert not np.array_equal(run(7), run(8))


def test_action_mapping():
    assert controls_from_action([0.0, -0.3, 0.5, 0.1]) == (0.5, 0.0, -0.3, 0.5, 0.1)
    assert controls_from_action([-0.9, 0, 0, 0])[:2] == pytest.approx((0.05, 1.0))  # idle + speedbrake
    assert controls_from_action([2.0, 0, 0, 0])[0] == 1.0  # clipped: full afterburner


def _k(position, heading_deg, pitch_deg=0.0, roll_deg=0.0, speed=250.0):
    h, p = math.radians(heading_deg), math.radians(pitch_deg)
    velocity = (speed * math.cos(p) * math.cos(h), speed * math.cos(p) * math.sin(h), -speed * math.sin(p))
    return Kinematics(tuple(position), velocity, math.radians(roll_deg), p, h, (0.0, 0.0, 0.0))


def test_geometry_by_hand():
    red, blue = _k((0, 0, -5000), 0.0), _k((1000, 0, -5000), 0.0)
    e = Engagement.of(red, blue)
    assert e.range_m == pytest.approx(1000) and e.ata == pytest.approx(0) and e.aspect == pytest.approx(0)
    assert e.threat_ata == pytest.approx(math.pi) and e.closing_mps == pytest.approx(0)
    side = Engagement.of(_k((0, 0, -5000), 90.0), blue)  # red faces east, blue is due north
    assert math.degrees(side.ata) == pytest.approx(90)
    assert side.own.to_body(side.los) == pytest.approx((0.0, -1000.0, 0.0), abs=1e-9)  # on the left wing
    rolled = _k((0, 0, -5000), 0.0, roll_deg=90.0)  # right wing down: body y points down
    assert rolled.to_body((0.0, 0.0, 100.0)) == pytest.approx((0.0, 100.0, 0.0), abs=1e-9)
    rotation = np.array(_k((0, 0, 0), 33.0, 12.0, -40.0).body_to_ned())
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
    flipped = e.flipped()
    assert flipped.ata == pytest.approx(e.threat_ata) and flipped.own is blue


def test_geodetic_round_trip():
    origin = (35.0, 139.0)
    north, east, down = geodetic_to_ned(*ned_to_geodetic(12_345.0, -6_789.0, origin), 3000.0, origin)
    assert (north, east, down) == pytest.approx((12_345.0, -6_789.0, -3000.0), abs=1e-6)


def test_recording_plots_and_exports_to_tacview(tmp_path):
    env = DogfightEnv(record=True, max_steps=40)
    env.reset(seed=0, options={"red": _ic(), "blue": _ic(north=600.0)})
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(4))
        done = terminated or truncated
    recording = env.recording
    assert len(recording.steps) == 41 and any(recording.red_locks)
    assert plot_trajectories(recording, tmp_path / "t.png").stat().st_size > 10_000
    lines = to_acmi(recording, tmp_path / "t.acmi").read_text().splitlines()
    assert lines[0] == "FileType=text/acmi/tacview" and lines[1] == "FileVersion=2.1"
    frames = [line for line in lines if line.startswith("#")]
    assert len(frames) == 41 and frames[1] == "#0.10"
    first_red = next(line for line in lines if line.startswith("101,"))
    lon, lat, alt = (float(v) for v in first_red.split("T=")[1].split(",")[0].split("|")[:3])
    assert abs(lon) < 1e-6 and abs(lat) < 1e-6 and alt == pytest.approx(6000, abs=1)
    assert "Color=Red" in first_red and sum(line.startswith("102,") for line in lines) == 41


def test_ppo_learner_trains_and_evaluates_on_the_dogfight():
    from pdo.config.loader import load_config
    from pdo.learner.ppo import PPOLearner

    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    config = load_config(root / "configs/dogfight/ppo.yaml", [
        "env.num_envs=2", "env.eval_episodes=1", "env.kwargs.max_steps=60", "learner.ppo.num_steps=32",
        "learner.ppo.minibatch_size=32", "learner.ppo.update_epochs=1",
    ])
    learner = PPOLearner(config, seed=0)
    _, stats = learner.train_iteration()
    evaluation = learner.evaluate()
    learner.close()
    assert np.isfinite(list(stats.values())).all()
    assert evaluation.descriptor.shape == (2,) and (np.abs(evaluation.descriptor) <= 1).all()
    assert evaluation.fitness == float(int(evaluation.fitness))  # the eval reward: whole lock steps


def test_the_energy_terms_of_the_potential_by_hand():
    """Red 600 m above the floor (margin 2000 m) at 90 m/s (margin 120 m/s): the floor term is
    -w_floor * (1 - 600/2000) = -0.7 w_floor and the stall term -w_stall * (1 - 90/120) = -0.25 w_stall."""
    options = {"red": _ic(alt=1600.0, speed=90.0), "blue": _ic(north=3000.0, heading=90.0)}
    plain = DogfightEnv()
    plain.reset(seed=0, options=options)
    energy = DogfightEnv(w_floor=2.0, w_stall=4.0)
    energy.reset(seed=0, options=options)
    e = energy.engagement
    assert e.own.altitude == pytest.approx(1600.0, abs=1.0) and e.own.speed == pytest.approx(90.0, abs=0.5)
    low, slow = 1 - (e.own.altitude - 1000.0) / 2000.0, 1 - e.own.speed / 120.0
    assert energy._phi(e) - plain._phi(plain.engagement) == pytest.approx(-2.0 * low - 4.0 * slow, abs=1e-9)
    high = DogfightEnv(w_floor=2.0, w_stall=4.0)
    high.reset(seed=0, options={"red": _ic(alt=5000.0, speed=250.0), "blue": _ic(north=3000.0, heading=90.0)})
    baseline = DogfightEnv()
    baseline.reset(seed=0, options={"red": _ic(alt=5000.0, speed=250.0), "blue": _ic(north=3000.0, heading=90.0)})
    assert high._phi(high.engagement) == pytest.approx(baseline._phi(baseline.engagement), abs=1e-12)  # none up high


DENSE = {"w_attack": 1.0, "w_defend": 0.5, "w_boundary": 2.0}


def test_the_dense_terms_by_hand():
    # red 600 m behind blue, both heading north, red 800 m above the floor: attack at ATA 0 in
    # lock range pays 1, blue's ATA on red is 180 degrees, the floor is 700 m inside the margin
    _, reward, _, _, info = _first_step(_ic(alt=1800.0), _ic(north=600.0, alt=1800.0), reward_mode="shaped",
                                        w_track=0, w_tail=0, w_threat=0, w_range=0, **DENSE)
    env = DogfightEnv(**DENSE)
    env.reset(seed=0, options={"red": _ic(alt=1800.0), "blue": _ic(north=600.0, alt=1800.0)})
    e = env.engagement
    attack = math.exp(-e.ata / math.radians(30)) * 1.0
    defend = math.exp(-e.threat_ata / math.radians(30)) * 1.0
    boundary = 1 - (e.own.altitude - 1000.0) / 1500.0
    assert env.dense_terms(e) == pytest.approx((attack, defend, boundary))
    assert e.ata < 0.01 and e.threat_ata > math.radians(179) and boundary == pytest.approx(0.4667, abs=1e-3)
    # the first step's dense reward is the same formula on the geometry after the step:
    # attack near 1, safety 0.5 * (1 - defend) near 0.5, boundary 2 * 0.47
    assert info["reward_dense"] == pytest.approx(reward - info["reward_eval"])
    assert info["reward_dense"] == pytest.approx(attack + 0.5 * (1 - defend) - 2 * boundary, abs=0.05)


def test_the_dense_terms_stay_out_of_the_eval_reward_and_default_off():
    red, blue = _ic(), _ic(north=600.0)
    _, eval_reward, _, _, info = _first_step(red, blue, reward_mode="eval", **DENSE)
    assert info["reward_dense"] == 0.0 and eval_reward == info["eval_reward"] == 1.0
    _, _, _, _, default = _first_step(red, blue, reward_mode="shaped")
    assert default["reward_dense"] == 0.0
    _, reward, _, _, dense = _first_step(red, blue, reward_mode="shaped", **DENSE)
    assert dense["reward_dense"] > 1.0 and reward == pytest.approx(dense["reward_eval"] + dense["reward_shaping"])
    assert dense["eval_reward"] == default["eval_reward"]


def test_a_step_in_the_arena_is_worth_at_least_zero_before_the_boundary_term():
    # head-on at 800 m: blue points straight at red, red at blue; far from every side
    env = DogfightEnv(w_attack=0.0, w_defend=1.0, w_boundary=0.0)
    env.reset(seed=0, options={"red": _ic(), "blue": _ic(north=800.0, heading=180.0)})
    assert env.dense_terms(env.engagement)[1] > 0.99 and env._dense(env.engagement) >= 0.0
    env.reset(seed=0, options={"red": _ic(), "blue": _ic(north=5000.0)})  # blue 5 km ahead, flying away
    assert env._dense(env.engagement) == pytest.approx(1.0, abs=1e-3)


def test_offensive_starts_put_red_behind_blue_and_leave_the_default_starts_alone():
    plain, zero = DogfightEnv(), DogfightEnv(offensive_start_share=0.0)
    for seed in range(5):
        assert np.array_equal(plain.reset(seed=seed)[0], zero.reset(seed=seed)[0])
    offensive = DogfightEnv(offensive_start_share=1.0)
    for seed in range(20):
        offensive.reset(seed=seed)
        e = offensive.engagement
        assert e.ata <= math.radians(30.5) and e.aspect <= math.radians(75.5), seed
        assert 2000.0 <= e.range_m <= 6000.0 + 600.0
    with pytest.raises(ValueError, match="offensive_start_share"):
        DogfightEnv(offensive_start_share=1.5)


def _blue_chasing_red_out_of_the_box(**kwargs) -> tuple[str, float, float]:
    """Red flies straight north out of the box with blue 2 km behind it: how the episode ends,
    blue's furthest north and its heading (degrees off north) when red leaves."""
    env = DogfightEnv(**kwargs)
    env.reset(seed=0, options={"red": _ic(north=10000.0), "blue": _ic(north=8000.0)})
    pilot, furthest, info = straight_and_level(6000.0), -math.inf, {}
    for _ in range(1000):
        _, _, terminated, truncated, info = env.step(pilot(env.kinematics()[0], None))
        blue = env.kinematics()[1]
        furthest = max(furthest, blue.position[0])
        if terminated or truncated:
            break
    heading = abs(math.degrees(math.atan2(blue.velocity[1], blue.velocity[0])))
    return info["termination"], furthest, heading


def test_the_expert_breaks_off_before_the_wall_where_red_leads_it_out():
    ending, furthest, heading = _blue_chasing_red_out_of_the_box()
    assert ending == "red_out_of_bounds" and furthest < 20000.0 - 4000.0 and heading > 60.0
    ending, furthest, heading = _blue_chasing_red_out_of_the_box(expert={"wall_guard_m": 0.0})
    assert ending == "red_out_of_bounds" and furthest > 20000.0 - 3000.0 and heading < 15.0


def _blue_climbing_after_red_at_the_ceiling(**expert) -> tuple[str | None, float]:
    """Red flies level 50 m under the ceiling, blue climbs after it from 1 km below: the ending
    within 90 s and blue's highest altitude."""
    env = DogfightEnv(expert=expert)
    env.reset(seed=0, options={"red": _ic(north=-8000.0, alt=11950.0, speed=200.0),
                               "blue": _ic(north=-11000.0, alt=11000.0, speed=320.0)})
    pilot, top, info = straight_and_level(11950.0), 0.0, {}
    for _ in range(900):
        _, _, terminated, truncated, info = env.step(pilot(env.kinematics()[0], None))
        top = max(top, env.kinematics()[1].altitude)
        if terminated or truncated:
            break
    return info.get("termination"), top


def test_the_ceiling_guard_keeps_the_expert_under_the_ceiling_where_red_leads_it_up():
    # (a 100 m guard without the look-ahead lets it through)
    ending, top = _blue_climbing_after_red_at_the_ceiling()
    assert ending is None and top < 12000.0 - 500.0
    ending, top = _blue_climbing_after_red_at_the_ceiling(ceiling_lookahead_s=0.0, ceiling_guard_m=100.0)
    assert ending == "blue_out_of_bounds" and top > 12000.0


def test_the_line_of_sight_direction_is_a_signed_unit_vector_in_body_axes():
    """With ``los_direction`` the observation ends with the unit line of sight: 15 degrees right of the
    nose reads sin(15 deg) on body y at any range, where the range-scaled one reads 0.013 at 500 m."""
    off = math.radians(15)
    for range_m in (500.0, 4000.0):
        env = DogfightEnv(los_direction=True)
        obs, _ = env.reset(seed=0, options={"red": _ic(), "blue": _ic(north=range_m * math.cos(off),
                                                                           east=range_m * math.sin(off))})
        assert env.observation_space.shape == (41,) and env.observation_space.contains(obs)
        np.testing.assert_allclose(obs[-3:], [math.cos(off), math.sin(off), 0.0], atol=2e-3)
        assert obs[15] == pytest.approx(range_m * math.sin(off) / 10_000, abs=2e-3)  # los_body_y, range-scaled
    default = DogfightEnv()
    assert default.observation_space.shape == (len(OBSERVATION_NAMES),) == (38,)  # saved agents unchanged
    assert len(default.reset(seed=0)[0]) == 38


@pytest.mark.parametrize("block", [1, 3, 256])
def test_the_experts_block_draws_are_the_generators_own_uniform_draws(block):
    from pdo.envs.dogfight.expert import UniformDraws

    bounds = [(-0.1, 0.1), (0.0, 1.0), (-3.0, 7.5)] * 200
    draws = UniformDraws(np.random.default_rng(5), block)
    scalar = np.random.default_rng(5)
    assert [draws.uniform(lo, hi) for lo, hi in bounds] == [scalar.uniform(lo, hi) for lo, hi in bounds]


@pytest.mark.parametrize("command", [0.0, -0.5, 1.2])
def test_an_expert_command_outside_the_action_range_is_refused(command):
    from pdo.envs.dogfight.expert import ExpertParams

    with pytest.raises(ValueError, match=r"expert command must lie in \(0, 1\]"):
        ExpertParams(command=command)
    with pytest.raises(ValueError, match="expert command"):
        DogfightEnv(expert={"command": command})
