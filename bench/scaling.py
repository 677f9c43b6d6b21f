"""The whole service at M = 1, 2, 4, ... learners, the learners spread over network namespaces
(hosts, as far as the network goes) that reach the coordinator's router only over veth links.

    sudo python bench/scaling.py [--sizes 1 2 4 8 16 --namespaces 2 --steps 8192 --router-per-namespace]

Per M: the learners' aggregate env steps per second; each learner's rate against the same learner
alone (``pdo train``, no service, measured first); and the CPU seconds that the coordinator
(which is the router), the archive, the diversifier and, with ``--router-per-namespace``, each
namespace's own ``pdo router`` spend per learner-hour, counted over the window in which every
learner trains (start-up and shut-down are not per learner-hour). On a machine with fewer cores than
learners the aggregate flattens where the cores run out; the service's cost per learner-hour is
what carries over to a bigger cluster (docs/experiments.md projects Table I from it).

The runs are PDO on Hopper-v5 at the rhythm of ``bench/service_runs.py`` (4 envs x 256 steps an
iteration, an evaluation of 3 episodes every 2 iterations, a priority archive of 6), access
control off (the namespaces have no certificates). Needs root and ``ip netns``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

from rich.console import Console
from rich.table import Table

from pdo.records.runlog import read_rows

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke" / "pdo-pendulum.yaml"
PORT = 7447
ROLES = {"pdo.archive_service.worker": "archive", "pdo.diversifier.worker": "diversifier"}


def sh(*args: str) -> None:
    subprocess.run(args, check=True, capture_output=True)


class Namespaces:
    """``count`` namespaces, each joined to the host by a veth pair: host 10.214.k.1, inside .2."""

    def __init__(self, count: int) -> None:
        tag = uuid.uuid4().hex[:5]
        self.names = [f"pdos{tag}{k}" for k in range(count)]
        for k, name in enumerate(self.names):
            host_dev, ns_dev = f"vs{tag}{k}h", f"vs{tag}{k}n"
            sh("ip", "netns", "add", name)
            sh("ip", "link", "add", host_dev, "type", "veth", "peer", "name", ns_dev)
            sh("ip", "link", "set", ns_dev, "netns", name)
            sh("ip", "addr", "add", f"10.214.{k}.1/24", "dev", host_dev)
            sh("ip", "link", "set", host_dev, "up")
            for command in (("ip", "addr", "add", f"10.214.{k}.2/24", "dev", ns_dev),
                            ("ip", "link", "set", ns_dev, "up"), ("ip", "link", "set", "lo", "up")):
                sh("ip", "netns", "exec", name, *command)

    def host_ip(self, k: int) -> str:
        return f"10.214.{k}.1"

    def close(self) -> None:
        for name in self.names:
            for pid in subprocess.run(["ip", "netns", "pids", name], capture_output=True, text=True).stdout.split():
                subprocess.run(["kill", "-9", pid], capture_output=True)
            subprocess.run(["ip", "netns", "del", name], capture_output=True)


def cpu_seconds(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def children(pid: int) -> list[int]:
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            found += [int(c) for c in (task / "children").read_text().split()]
        except (FileNotFoundError, ProcessLookupError):
            continue
    return found


def role_of(pid: int) -> str | None:
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return next((role for module, role in ROLES.items() if module in cmdline), None)


def learner_settings(steps: int) -> list[str]:
    return ["run_id=bench-scaling", "env.id=Hopper-v5", "env.num_envs=4", "env.eval_episodes=3",
            "learner.ppo.num_steps=256", "learner.ppo.minibatch_size=64", "learner.ppo.update_epochs=5",
            "learner.ppo.hidden_sizes=[64, 64]", "learner.eval_interval=2", f"budget.env_steps_per_learner={steps}",
            "archive={kind: priority, capacity: 6}", "logging.progress=false", "logging.tensorboard=false"]


def alone_rate(steps: int, tmp: Path) -> float:
    """The same learner with no service at all (``pdo train``): the baseline of every learner's rate."""
    sets = [*learner_settings(steps), "method=ppo", "population=1", "diversity.enabled=false"]
    subprocess.run([sys.executable, "-m", "pdo.cli", "train", str(SMOKE), "--run-dir", str(tmp / "alone"),
                    *[f"--set={s}" for s in sets]], check=True, capture_output=True)
    rows = read_rows(tmp / "alone" / "metrics.csv")
    first, last = rows[0], rows[-1]
    return (int(last["env_steps"]) - int(first["env_steps"])) / (float(last["wall_time"]) - float(first["wall_time"]))


def one_size(m: int, namespaces: Namespaces, steps: int, per_namespace_router: bool, tmp: Path) -> dict:
    """PDO at M >= 2; M = 1 is PBT (PDO needs a population to diversify): one learner and the archive."""
    run = tmp / f"m{m}"
    sets = [*learner_settings(steps), f"method={'pdo' if m >= 2 else 'pbt'}", f"population={m}",
            "exploitation.start_steps=2048", "diversity.include_std=false",
            f"zenoh.listen=[tcp/0.0.0.0:{PORT}]", "zenoh.access_control=false"]
    if m == 1:
        sets.append("diversity.enabled=false")
    coordinator = subprocess.Popen([sys.executable, "-m", "pdo.cli", "run", str(SMOKE),
                                    "--run-dir", str(run), "--no-local-learners", *[f"--set={s}" for s in sets]],
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    routers, learners = [], []
    count = len(namespaces.names)
    for k, name in enumerate(namespaces.names[:m]):
        if per_namespace_router:
            routers.append(subprocess.Popen(["ip", "netns", "exec", name, sys.executable, "-m", "pdo.cli",
                                             "router", "--listen", f"tcp/127.0.0.1:{PORT}", "--connect",
                                             f"tcp/{namespaces.host_ip(k)}:{PORT}"],
                                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    for i in range(m):
        k = i % count
        endpoint = f"tcp/127.0.0.1:{PORT}" if per_namespace_router else f"tcp/{namespaces.host_ip(k)}:{PORT}"
        learners.append(subprocess.Popen(["ip", "netns", "exec", namespaces.names[k], sys.executable, "-m",
                                          "pdo.cli.app", "worker", "--connect", endpoint, "--role", "learner",
                                          "--run-dir", str(tmp / f"m{m}-learner{i}"), "--wait", "120"],
                                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    samples: list[tuple[float, dict[int, tuple[str, float]]]] = []  # (time, pid -> (role, CPU s so far))
    while coordinator.poll() is None:
        watched = {coordinator.pid: "coordinator"} | {r.pid: "router" for r in routers}
        watched |= {c: role for c in children(coordinator.pid) if (role := role_of(c))}
        now = time.time()
        samples.append((now, {pid: (role, cpu) for pid, role in watched.items()
                              if (cpu := cpu_seconds(pid)) is not None}))
        time.sleep(0.5)
    output = coordinator.communicate()[0]
    for process in (*learners, *routers):
        if process.poll() is None:
            process.terminate()
        process.wait(timeout=60)
    if coordinator.returncode != 0:
        raise SystemExit(f"the M = {m} run failed:\n{output[-3000:]}")
    rates, windows = [], []
    for i in range(m):
        rows = read_rows(next((tmp / f"m{m}-learner{i}").glob("learners/*/progress.csv")))
        first, last = rows[0], rows[-1]
        windows.append((float(first["time"]), float(last["time"])))
        rates.append((int(last["env_steps"]) - int(first["env_steps"])) / (windows[-1][1] - windows[-1][0]))
    # the service's CPU while every learner trains: start-up and shut-down are not per learner-hour
    begin, end = max(w[0] for w in windows), min(w[1] for w in windows)
    at_begin = min(samples, key=lambda s: abs(s[0] - begin))
    at_end = min(samples, key=lambda s: abs(s[0] - end))
    cpu: dict[str, float] = {}
    for pid, (role, seconds) in at_end[1].items():
        cpu[role] = cpu.get(role, 0.0) + seconds - at_begin[1].get(pid, (role, seconds))[1]
    hours = m * max(at_end[0] - at_begin[0], 1e-9) / 3600
    return {"m": m, "rates": rates, "learner_hours": hours, "cpu": cpu, "window_s": at_end[0] - at_begin[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    parser.add_argument("--namespaces", type=int, default=2)
    parser.add_argument("--steps", type=int, default=8192, help="env steps per learner")
    parser.add_argument("--router-per-namespace", action="store_true",
                        help="a pdo router in each namespace, peered with the coordinator's; learners use it")
    args = parser.parse_args()
    if os.geteuid() != 0:
        raise SystemExit("bench/scaling.py needs root (ip netns)")
    namespaces = Namespaces(args.namespaces)
    results = []
    try:
        with tempfile.TemporaryDirectory() as tmp:
            alone = alone_rate(args.steps, Path(tmp))
            for m in args.sizes:
                results.append(one_size(m, namespaces, args.steps, args.router_per_namespace, Path(tmp)))
                print(f"M = {m}: done", flush=True)
    finally:
        namespaces.close()
    roles = ("coordinator", "archive", "diversifier", *(("router",) if args.router_per_namespace else ()))
    hops = "a router per namespace" if args.router_per_namespace else "the coordinator's router over veth"
    table = Table(title=f"PDO on Hopper-v5, {args.steps} steps per learner, learners in {args.namespaces} "
                        f"namespaces via {hops}, {os.cpu_count()} cores")
    for column in ("M", "aggregate env steps/s", "per learner / alone (mean, min)",
                   "window s", *[f"{role} CPU s per learner-hour" for role in roles],
                   "service CPU s per learner-hour"):
        table.add_column(column, justify="right")
    table.add_row("the learner alone, pdo train (baseline)", f"{alone:.0f}", "1.00", *[""] * (len(roles) + 2))
    for r in results:
        per = [rate / alone for rate in r["rates"]]
        costs = [r["cpu"].get(role, 0.0) / r["learner_hours"] for role in roles]
        table.add_row(f"{r['m']}" + (" (PBT)" if r["m"] == 1 else ""), f"{sum(r['rates']):.0f}",
                      f"{statistics.mean(per):.2f}, {min(per):.2f}", f"{r['window_s']:.0f}",
                      *[f"{c:.0f}" for c in costs], f"{sum(costs):.0f}")
    Console(width=160).print(table)


if __name__ == "__main__":
    main()
