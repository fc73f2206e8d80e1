"""Random valid scenarios of the paper's kind, seeded: for the scaling benchmark and safety campaigns.

`generate_scenario(n_agents, seed)` draws a team and returns the YAML text in exactly the format
`ltl_coord_core.scenario` loads, after loading it back through `parse_scenario` (the one
validator); `write_scenario(path, n_agents, seed)` also writes it and returns the loaded scenario.
The same `(n_agents, seed, options)` always gives the same bytes.

What is drawn (numpy PCG64 stream of the seed):
- radii r_i and sensing radii d_con,i per agent, d_con,i > 2 max_j r_j (the sensing-radius rule);
- a connected, collision-free start (Assumption 2): a random spanning tree grown outward from a
  root at the origin — each new agent is placed at a tree edge length drawn from one of three
  bands: close to contact (clearance a few cm), close to d_con (edge ratio just below 1) or in
  between — and it must keep a clearance margin to every placed agent and stay a margin away from
  every pair's edge threshold min(d_con,i, d_con,j) on either side;
- points of interest in a box around the start, and per agent a label of some points with one
  agent-specific service each (`s<agent>_<point>`), and a GF-style task over those services;
- masses B_i (b I_3 or a symmetric positive definite 3x3 matrix), uncertainty alpha_i, w1, w2
  and the bound scale of Assumption 1, written as explicit numbers (no `{random: ...}`).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from ltl_coord_core.scenario import Scenario, parse_scenario

__all__ = ["GeneratorOptions", "GenerationError", "generate_scenario", "write_scenario"]


class GenerationError(RuntimeError):
    """The generator could not place the team within its attempt budget (options too tight)."""


@dataclass(frozen=True)
class GeneratorOptions:
    """Ranges of the draws; every (lo, hi) is uniform in [lo, hi)."""

    radius: tuple[float, float] = (0.5, 1.0)  # r_i [m]
    d_con: tuple[float, float] = (3.0, 4.5)  # d_con,i [m]; must exceed 2 * radius[1]
    points: tuple[int, int] = (3, 6)  # number of points of interest, inclusive
    point_box: float = 12.0  # points in [-box, box]^3 [m]
    close_contact_fraction: float = 0.25  # tree edges in the near-contact band
    close_dcon_fraction: float = 0.25  # tree edges in the near-d_con band
    contact_clearance: tuple[float, float] = (0.02, 0.10)  # near-contact band: ||x_i-x_j|| - r_i - r_j [m]
    dcon_ratio: tuple[float, float] = (0.95, 0.99)  # near-d_con band: ||x_i-x_j|| / min(d_con) [1]
    min_clearance: float = 0.02  # every pair at t0 keeps at least this clearance [m]
    edge_margin: float = 0.01  # every pair's ratio to min(d_con) stays outside [1-m, 1+m] [1]
    mass: tuple[float, float] = (1.0, 2.0)  # b_i of B_i [kg]
    full_inertia_fraction: float = 0.3  # agents with a non-diagonal SPD B_i
    alpha: tuple[float, float] = (0.0, 2.0)  # [1/s]
    w1: tuple[float, float] = (0.5, 3.0)  # [rad/s]
    w2: tuple[float, float] = (0.0, 2.0 * math.pi)  # [rad]
    fbar_scale: tuple[float, float] = (0.5, 2.0)  # [1]
    duration: float = 100.0  # [s]
    control_period: float = 0.01  # [s]
    integration_step: float = 0.01  # [s]
    gains: dict[str, float] = field(
        default_factory=lambda: {
            "mu_c": 3.0,
            "mu": 25.0,
            "mu_a": 0.1,
            "mu_con": 0.1,
            "mu_col": 0.1,
            "beta_col_bar": 1.0,
            "beta_con_bar": 1.0,
            "beta": 1.0,
        }
    )
    attempts: int = 2000  # placement attempts per agent


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _place_team(
    rng: np.random.Generator, radii: np.ndarray, d_con: np.ndarray, opt: GeneratorOptions
) -> np.ndarray:
    """Initial positions: a spanning tree grown outward, every pair checked against all placed."""
    n = len(radii)
    pos = np.zeros((n, 3))
    for k in range(1, n):
        for _ in range(opt.attempts):
            # outward growth: parents far from the centroid are preferred
            placed = pos[:k]
            centre = placed.mean(axis=0)
            spread = np.linalg.norm(placed - centre, axis=1)
            weights = 1.0 + spread
            parent = int(rng.choice(k, p=weights / weights.sum()))
            contact = radii[k] + radii[parent]  # r_k + r_p [m]
            limit = min(d_con[k], d_con[parent])  # edge threshold min(d_con,k, d_con,p) [m]
            band = rng.uniform()
            if band < opt.close_contact_fraction:
                dist = contact + _uniform(rng, opt.contact_clearance)
            elif band < opt.close_contact_fraction + opt.close_dcon_fraction:
                dist = limit * _uniform(rng, opt.dcon_ratio)
            else:
                dist = float(rng.uniform(contact + opt.contact_clearance[1], limit * opt.dcon_ratio[0]))
            outward = pos[parent] - centre
            norm = float(np.linalg.norm(outward))
            direction = _unit(rng) + (outward / norm if norm > 1e-9 else 0.0)
            direction /= np.linalg.norm(direction)
            candidate = pos[parent] + dist * direction
            if _admissible(candidate, k, pos[:k], radii, d_con, opt, parent):
                pos[k] = candidate
                break
        else:
            raise GenerationError(
                f"could not place agent {k + 1} of {n} in {opt.attempts} attempts "
                "(loosen the clearance or margin options)"
            )
    return pos


def _admissible(
    x: np.ndarray,
    k: int,
    placed: np.ndarray,
    radii: np.ndarray,
    d_con: np.ndarray,
    opt: GeneratorOptions,
    parent: int,
) -> bool:
    dist = np.linalg.norm(placed - x, axis=1)
    clearance = dist - (radii[:k] + radii[k])  # ||x_k - x_j|| - (r_k + r_j) [m]
    if clearance.min() < opt.min_clearance:
        return False
    ratio = dist / np.minimum(d_con[:k], d_con[k])
    if np.any(np.abs(ratio - 1.0) <= opt.edge_margin):
        return False
    return bool(ratio[parent] < 1.0)


def _inertia(rng: np.random.Generator, opt: GeneratorOptions) -> float | list[list[float]]:
    b = _uniform(rng, opt.mass)
    if rng.uniform() >= opt.full_inertia_fraction:
        return b
    # B = b (I + S) with a small symmetric S, ||S|| < 1/2 keeps B positive definite
    s = rng.uniform(-0.15, 0.15, size=(3, 3))
    s = (s + s.T) / 2.0
    matrix = b * (np.eye(3) + s)
    return [[float(c) for c in row] for row in matrix]


def _task(rng: np.random.Generator, services: list[str]) -> str:
    """A GF-style task over the agent's services (each service at a distinct point)."""
    picked = [str(s) for s in rng.permutation(services)]
    kind = int(rng.integers(0, 4))
    if kind == 0:  # G F a & G F b (& G F c)
        m = min(len(picked), int(rng.integers(2, 4)))
        return " & ".join(f"G F {s}" for s in picked[:m])
    if kind == 1:  # F a & G F b & G F c
        rest = picked[1:] if len(picked) > 2 else picked
        return f"F {picked[0]} & " + " & ".join(f"G F {s}" for s in rest[:2])
    if kind == 2:  # G F (a & X (b & X c)): a cyclic sequence, as in the paper's agents 1 and 4
        seq = picked[: min(len(picked), 3)]
        text = seq[-1]
        for s in reversed(seq[:-1]):
            text = f"{s} & X ({text})" if " " in text else f"{s} & X {text}"
        return f"G F ({text})"
    # G F a & G F (b & X c): a recurrence plus a recurring pair, as in the paper's agent 5
    if len(picked) < 3:
        return f"G F {picked[0]} & G F ({picked[1]} & X {picked[0]})"
    return f"G F {picked[0]} & G F ({picked[1]} & X {picked[2]})"


def _document(n_agents: int, seed: int, opt: GeneratorOptions) -> dict[str, object]:
    """The scenario as the YAML tree `generate_scenario` dumps (keys as in scenarios/paper.yaml)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, n_agents]))
    radii = rng.uniform(*opt.radius, size=n_agents)
    d_con = rng.uniform(*opt.d_con, size=n_agents)
    positions = _place_team(rng, radii, d_con, opt)
    n_points = int(rng.integers(opt.points[0], opt.points[1] + 1))
    points = {
        f"c{k + 1}": [float(c) for c in rng.uniform(-opt.point_box, opt.point_box, size=3)]
        for k in range(n_points)
    }
    names = list(points)
    priorities = [int(p) + 1 for p in rng.permutation(n_agents)]
    agents: list[dict[str, object]] = []
    for i in range(n_agents):
        agent_id = i + 1
        m = int(rng.integers(2, n_points + 1))
        chosen = sorted((str(p) for p in rng.choice(names, size=m, replace=False)), key=names.index)
        labels = {p: [f"s{agent_id}_{p}"] for p in chosen}
        services = [s for p in chosen for s in labels[p]]
        agents.append(
            {
                "id": agent_id,
                "priority": priorities[i],
                "initial_position": [float(c) for c in positions[i]],
                "radius": float(radii[i]),
                "d_con": float(d_con[i]),
                "inertia": _inertia(rng, opt),
                "uncertainty": {
                    "alpha": _uniform(rng, opt.alpha),
                    "w1": _uniform(rng, opt.w1),
                    "w2": _uniform(rng, opt.w2),
                },
                "fbar_scale": _uniform(rng, opt.fbar_scale),
                "labels": labels,
                "formula": _task(rng, services),
            }
        )
    return {
        "name": f"generated-n{n_agents}-s{seed}",
        "description": f"Random scenario of the paper's kind: {n_agents} agents, seed {seed} "
        "(ltl_coord_core.scenario_gen).",
        "points": points,
        "agent_defaults": {"gravity": {"acceleration": [0.0, 0.0, -9.81]}},
        "agents": agents,
        "gains": dict(opt.gains),
        "simulation": {
            "duration": opt.duration,
            "control_period": opt.control_period,
            "integration_step": opt.integration_step,
            "seed": seed,
            "a_hat0": 0.0,
        },
    }


class _FlowListDumper(yaml.SafeDumper):
    """Short numeric lists ([x, y, z], matrix rows, service lists) in flow style, like paper.yaml."""


def _represent_list(dumper: yaml.SafeDumper, data: list[object]) -> yaml.SequenceNode:
    flow = all(not isinstance(x, (dict, list)) for x in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_FlowListDumper.add_representer(list, _represent_list)


def generate_scenario(
    n_agents: int, seed: int, options: GeneratorOptions | None = None
) -> tuple[str, Scenario]:
    """YAML text of a random valid scenario and its loaded form (validated by `parse_scenario`)."""
    if n_agents < 1:
        raise ValueError(f"n_agents must be >= 1, got {n_agents}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    opt = options or GeneratorOptions()
    if not opt.d_con[0] > 2.0 * opt.radius[1]:
        raise ValueError(f"d_con range {opt.d_con} must start above 2 * max radius {opt.radius[1]}")
    doc = _document(n_agents, seed, opt)
    header = (
        f"# Generated by ltl_coord_core.scenario_gen (n_agents={n_agents}, seed={seed}); "
        "units as in scenarios/paper.yaml.\n"
    )
    text = header + yaml.dump(
        doc, Dumper=_FlowListDumper, sort_keys=False, width=100, default_flow_style=False
    )
    return text, parse_scenario(text)


def write_scenario(
    path: str | Path, n_agents: int, seed: int, options: GeneratorOptions | None = None
) -> Scenario:
    """Write the generated scenario to `path` and return it as loaded from that file."""
    from ltl_coord_core.scenario import load_scenario

    text, _ = generate_scenario(n_agents, seed, options)
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(text, encoding="utf-8")
    return load_scenario(target)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="scenario_gen", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--agents", type=int, required=True, help="number of agents N")
    p.add_argument("--seed", type=int, default=0, help="seed of every draw (default 0)")
    p.add_argument("--duration", type=float, default=GeneratorOptions.duration, help="[s]")
    p.add_argument("-o", "--out", help="write here (default: stdout)")
    a = p.parse_args(argv)
    opt = GeneratorOptions(duration=a.duration)
    try:
        if a.out:
            write_scenario(a.out, a.agents, a.seed, opt)
        else:
            sys.stdout.write(generate_scenario(a.agents, a.seed, opt)[0])
    except (ValueError, GenerationError) as exc:
        print(f"scenario_gen: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
