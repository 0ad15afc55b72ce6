#!/usr/bin/env python3
"""Solve a Cassandra .pomdp file (as `dsmc export --format pomdp` writes it) with pomdp_py's
POUCT at its start belief: an independent, established solver for cross-checks.

    python3 tests/reference/pomdp_py_pouct.py MODEL.pomdp [--sims 20000] [--depth 25]

Prints one JSON object: the best first action, POUCT's value estimate of it and the versions
of pomdp_py and Python. Exits 3 (with a message) when pomdp_py is not installed, so that
callers can say what to install. With PYTHONHASHSEED=0 and a fixed --seed the figures are
reproducible for one version of pomdp_py.
"""

import argparse
import importlib.metadata
import json
import random
import sys

try:
    import pomdp_py
except ImportError:
    print("pomdp_py is not installed (pip install pomdp-py)", file=sys.stderr)
    sys.exit(3)


def parse(path):
    """The subset of the format dsm writes: T entries (after an optional `identity` default),
    O rows (after an optional default for every end state `*`) and R, per next state or as
    the expected reward of (action, state) (`R: a : s : * : * r`, next state `*`; `s` may be
    `*`, a default). Later entries replace earlier ones, as the format says; the result is
    explicit per (state, action), rows in the order written."""
    m = {"T": {}, "O": {}, "R": {}}
    identity, o_default, r_default = set(), {}, {}
    explicit = set()
    pending_identity = None

    def named(kind, tok):
        """A state or action by name, or by its position in the header's list (`*` kept)."""
        return m[kind][int(tok)] if tok.isdigit() else tok

    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.split("#")[0].strip()
            if not line:
                continue
            if line == "identity" and pending_identity is not None:
                identity.add(pending_identity)
                pending_identity = None
                continue
            key, _, rest = line.partition(":")
            rest = rest.strip()
            if key in ("states", "actions", "observations"):
                m[key] = rest.split()
            elif key == "discount":
                m["discount"] = float(rest)
            elif key == "start":
                m["start"] = [float(x) for x in rest.split()]
            elif key == "T":
                fields = [x.strip() for x in rest.split(":")]
                if len(fields) == 1:
                    pending_identity = named("actions", fields[0])
                    continue
                a, s, tail = fields
                s2, p = tail.split()
                a, s, s2 = named("actions", a), named("states", s), named("states", s2)
                row = m["T"].setdefault((s, a), {})
                # The first entry of a row replaces the identity's loop as a whole.
                if (s, a) not in explicit:
                    explicit.add((s, a))
                    row.clear()
                if float(p) == 0.0:
                    row.pop(s2, None)
                else:
                    row[s2] = float(p)
            elif key == "O":
                a, tail = [x.strip() for x in rest.split(":", 1)]
                s2, *ps = tail.split()
                a, s2 = named("actions", a), named("states", s2)
                if s2 == "*":
                    o_default[a] = [float(p) for p in ps]
                else:
                    m["O"][(a, s2)] = [float(p) for p in ps]
            elif key == "R":
                parts = [x.strip() for x in rest.split(":")]
                a, s, s2 = parts[0], parts[1], parts[2].split()[0]
                a, s, s2 = named("actions", a), named("states", s), named("states", s2)
                r = float(parts[-1].split()[-1])
                if s == "*":
                    r_default[a] = r
                else:
                    m["R"][(a, s, s2)] = r
    for a in m["actions"]:
        for s in m["states"]:
            if a in identity and (s, a) not in explicit:
                m["T"][(s, a)] = {s: 1.0}
            if a in o_default:
                m["O"].setdefault((a, s), o_default[a])
            if a in r_default:
                m["R"].setdefault((a, s, "*"), r_default[a])
    m["T"] = {k: list(v.items()) for k, v in m["T"].items()}
    return m


class State(pomdp_py.State):
    def __init__(self, name):
        self.name = name

    def __hash__(self):
        return hash(self.name)

    def __eq__(self, other):
        return isinstance(other, State) and self.name == other.name


class Action(pomdp_py.Action):
    def __init__(self, name):
        self.name = name

    def __hash__(self):
        return hash(self.name)

    def __eq__(self, other):
        return isinstance(other, Action) and self.name == other.name


class Obs(pomdp_py.Observation):
    def __init__(self, name):
        self.name = name

    def __hash__(self):
        return hash(self.name)

    def __eq__(self, other):
        return isinstance(other, Obs) and self.name == other.name


def draw(pairs):
    x = random.random()
    for item, p in pairs:
        if x < p:
            return item
        x -= p
    return pairs[-1][0]


class T(pomdp_py.TransitionModel):
    def __init__(self, m):
        self.m = m

    def sample(self, state, action):
        return State(draw(self.m["T"][(state.name, action.name)]))

    def probability(self, next_state, state, action):
        return dict(self.m["T"][(state.name, action.name)]).get(next_state.name, 0.0)


class O(pomdp_py.ObservationModel):
    def __init__(self, m):
        self.m = m

    def sample(self, next_state, action):
        row = self.m["O"][(action.name, next_state.name)]
        return Obs(draw(list(zip(self.m["observations"], row))))

    def probability(self, observation, next_state, action):
        row = self.m["O"][(action.name, next_state.name)]
        return row[self.m["observations"].index(observation.name)]


class R(pomdp_py.RewardModel):
    def __init__(self, m):
        self.m = m

    def sample(self, state, action, next_state):
        r = self.m["R"]
        key = (action.name, state.name)
        return r.get(key + (next_state.name,), r.get(key + ("*",), 0.0))


class Policy(pomdp_py.RolloutPolicy):
    """Random rollouts over the actions that are not the export's invalid self-loops."""

    def __init__(self, m):
        self.m = m
        self.actions = [Action(a) for a in m["actions"]]
        worst = min(m["R"].values(), default=0.0)
        self.invalid = {(a, s) for (a, s, s2), r in m["R"].items() if s2 in (s, "*") and r <= worst}

    def get_all_actions(self, state=None, history=None):
        if state is None:
            return self.actions
        ok = [a for a in self.actions if (a.name, state.name) not in self.invalid]
        return ok or self.actions

    def rollout(self, state, history=None):
        return random.choice(self.get_all_actions(state))

    def sample(self, state):
        return self.rollout(state)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model")
    ap.add_argument("--sims", type=int, default=20000)
    ap.add_argument("--depth", type=int, default=25)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    random.seed(args.seed)
    m = parse(args.model)
    belief = pomdp_py.Histogram(
        {State(s): p for s, p in zip(m["states"], m["start"]) if p > 0}
    )
    policy = Policy(m)
    agent = pomdp_py.Agent(belief, policy, T(m), O(m), R(m))
    # UCB's exploration constant on the scale of the rewards (the export's invalid-action
    # penalty aside), or random rollouts make every real plan look worse than giving up.
    worst = min(m["R"].values(), default=0.0)
    scale = max((abs(r) for r in m["R"].values() if r > worst), default=1.0)
    planner = pomdp_py.POUCT(
        max_depth=args.depth,
        num_sims=args.sims,
        discount_factor=m["discount"],
        exploration_const=scale,
        rollout_policy=policy,
    )
    action = planner.plan(agent)
    value = agent.tree[action].value
    print(
        json.dumps(
            {
                "action": action.name,
                "value": value,
                "sims": args.sims,
                "pomdp_py": importlib.metadata.version("pomdp-py"),
                "python": sys.version.split()[0],
            }
        )
    )


if __name__ == "__main__":
    main()
