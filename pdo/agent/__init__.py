"""The agent: what a saved agent holds and how it is checked (layout, schema, sense, the safetensors
file), the networks that act and their observation statistics, and deterministic evaluation. Shared
by every role: the learners train it, the diversifier changes its policy part, the archive checks it,
`pdo evaluate` replays it. Imports torch only in nets, policy and evaluation."""
