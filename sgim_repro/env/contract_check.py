"""The checker of any environment's contract: the Gymnasium env-checker idea applied to any environment.

:func:`check_contract` runs on any :class:`~sgim_repro.env.base.Environment` (built-in or an import path
``MODULE:FACTORY``) and checks the protocol: its attributes; that ``execute`` refuses bad policies with a
``ValueError`` (:class:`~sgim_repro.env.base.PolicyError`) and accepts the corners of ``[-1, 1]^d``; the
outcomes' types, dimensions, numbers and ``info``; the share of random policies that land inside each
outcome type's bounds; determinism in this process and in a fresh one (a deterministic environment), or
the seeding contract and the measured noise (a noisy one); the trace; the teachers' answers; the speed.

It knows no particular environment: :func:`sgim_repro.env.env_check.check_env` runs it on the environment a
:class:`~sgim_repro.experiment.RunConfig` names and then, for the tabletop arm, that arm's own required
properties (:mod:`sgim_repro.env.tabletop_check`). Every check is one
:class:`~sgim_repro.env.check_report.CheckLine`: ``ok``, ``warn`` (worth knowing, never a failure) or ``FAIL``
with its reason; speed is reported, never a failure.
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import os
import pickle
import statistics
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import Config, option, positive
from ..seeding import generator
from .base import Outcome, PolicyError, Request, Teacher, Trace, check_policy
from .check_report import CheckReport
from .factory import EnvError, check_environment
from .rebuild import rebuild_env, rebuild_recipe


@dataclass(frozen=True)
class ContractConfig(Config):
    """Sample sizes of the generic environment checker (:func:`check_contract`)."""

    seed: int = option(
        12345, "Seed of the checker's own policies and generators.", "ours", check=lambda v: v >= 0, expect=">= 0"
    )
    random_policies: int = option(
        300,
        "Uniform random policies whose outcomes are checked (types, dimensions, numbers, bounds) and timed.",
        "ours",
        check=lambda v: v >= 1,
        expect=">= 1",
    )
    repeat_policies: int = option(
        8,
        "Policies executed twice: in-process determinism, or the same and different seeds of a noisy world.",
        "ours",
        check=lambda v: v >= 1,
        expect=">= 1",
    )
    digest_policies: int = option(
        32,
        "Policies whose outcomes' digest is compared with the one a fresh Python process computes.",
        "ours",
        check=lambda v: v >= 1,
        expect=">= 1",
    )
    noise_seeds: int = option(
        20,
        "A noisy world: seeds one policy is executed under, to state the noise (std per dimension).",
        "ours",
        check=lambda v: v >= 2,
        expect=">= 2",
    )
    subprocess_timeout: float = option(
        300.0, "Seconds the fresh process may take.", "ours", check=positive, expect="> 0"
    )


def _key(o: Any) -> tuple:
    """What two outcomes must share to be equal: the type and the exact bits of the value."""
    try:
        return (o.kind, tuple(float(v).hex() for v in o.value))
    except (AttributeError, TypeError, ValueError):
        return (getattr(o, "kind", None), repr(getattr(o, "value", o)))


def _show(o: Any) -> str:
    return f"{getattr(o, 'kind', '?')} {tuple(getattr(o, 'value', ()))}"


def contract_digest(env: Any, policies: np.ndarray, seed: int) -> str:
    """sha256 of the outcomes (type and exact value bits) of ``policies``, executed in order with one
    generator (``check-digest`` under ``seed``): equal in every process for a reproducible environment."""
    rng = generator(seed, "check-digest")
    h = hashlib.sha256()
    for p in policies:
        kind, value = _key(env.execute(np.asarray(p, dtype=np.float64), rng))
        h.update(f"{kind}\0{value}\n".encode())
    return h.hexdigest()


def _digest_in_child(payload: dict) -> None:
    """The fresh process's side of :func:`fresh_process_digest` (its ``sys.path`` is already the parent's).

    Whatever the environment's module prints goes to stderr: stdout carries the digest alone."""
    answer, sys.stdout = sys.stdout, sys.stderr
    env = rebuild_env(payload)
    digest = contract_digest(env, payload["policies"], payload["seed"])
    answer.write(digest + "\n")


_CHILD = (
    "import pickle, sys\n"
    "d = pickle.load(sys.stdin.buffer)\n"
    "sys.path[:] = d['path']\n"
    "from sgim_repro.env.contract_check import _digest_in_child\n"
    "_digest_in_child(d)\n"
)


def fresh_process_digest(spec: str, options: Mapping[str, Any], policies: np.ndarray, seed: int, timeout: float) -> str:
    """:func:`contract_digest` computed by a fresh ``python -P`` that builds the environment from ``spec`` and
    ``options`` itself, with this process's ``sys.path`` and working folder (so ``toy_env`` is found there too).

    Raises:
        RuntimeError: the process failed (its last line of stderr) or timed out.
    """
    payload = {**rebuild_recipe(spec, options), "policies": policies, "seed": seed}
    try:
        out = subprocess.run(
            [sys.executable, "-P", "-c", _CHILD],
            input=pickle.dumps(payload),
            capture_output=True,
            cwd=os.getcwd(),
            timeout=timeout,
        )
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"the fresh process took more than {timeout:g} s") from None
    if out.returncode != 0:
        err = out.stderr.decode(errors="replace").strip().splitlines()
        raise RuntimeError(f"the fresh process failed: {err[-1] if err else f'exit {out.returncode}'}")
    return out.stdout.decode().strip()


def _protocol(rep: CheckReport, env: Any, spec: str) -> bool:
    try:
        check_environment(env, spec)
        if not isinstance(env.name, str) or not env.name:
            raise EnvError(f"environment {spec!r}: name = {env.name!r}, expected a non-empty string")
    except EnvError as exc:
        rep.fail("protocol", str(exc))
        return False
    types_ = ", ".join(f"{s.name} ({s.dim}-D: {', '.join(s.labels)})" for s in env.spaces)
    rep.values.update(name=env.name, policy_dim=env.policy_dim, deterministic=env.deterministic)
    rep.values["spaces"] = {
        s.name: {"labels": list(s.labels), "low": list(s.low), "high": list(s.high)} for s in env.spaces
    }
    rep.passed(
        "protocol",
        f"{env.name!r}: policy_dim {env.policy_dim}, outcome types {types_}, "
        + ("deterministic" if env.deterministic else "noisy (deterministic = False)"),
    )
    return True


def _bad_policies(dim: int) -> list[tuple[str, np.ndarray]]:
    def at(i: int, v: float) -> np.ndarray:
        p = np.zeros(dim)
        p[i] = v
        return p

    shorter = ("a scalar", np.float64(0.0)) if dim == 1 else (f"shape ({dim - 1},)", np.zeros(dim - 1))
    return [
        (f"shape ({dim + 1},)", np.zeros(dim + 1)),
        shorter,
        (f"shape (1, {dim})", np.zeros((1, dim))),
        ("NaN", at(0, math.nan)),
        ("+inf", at(dim - 1, math.inf)),
        ("-inf", at(0, -math.inf)),
        ("1.5", at(dim - 1, 1.5)),
        ("-1.01", at(0, -1.01)),
    ]


def _policy_checks(rep: CheckReport, env: Any, cfg: ContractConfig) -> None:
    dim = env.policy_dim
    ran, wrong = [], []
    for what, p in _bad_policies(dim):
        try:
            env.execute(p, generator(cfg.seed, "check-bad-policy"))
        except ValueError:
            continue
        except Exception as exc:  # noqa: BLE001 -- the wrong kind of refusal, named
            wrong.append(f"{what} ({type(exc).__name__})")
            continue
        ran.append(what)
    rep.require(
        "policy_refusal",
        not ran and not wrong,
        "; ".join(
            ([f"ran policies it must refuse: {', '.join(ran)}"] if ran else [])
            + ([f"refused with an error that is not a ValueError: {', '.join(wrong)}"] if wrong else [])
        )
        + " (validate with sgim_repro.env.base.check_policy, which raises PolicyError)",
        f"refused all {len(_bad_policies(dim))} bad policies (wrong shape, NaN, inf, outside [-1, 1]) with a ValueError",
    )
    alt = np.where(np.arange(dim) % 2 == 0, 1.0, -1.0)
    good = [("all -1", -np.ones(dim)), ("all +1", np.ones(dim)), ("zeros", np.zeros(dim)), ("+1, -1, ...", alt)]
    good.append(("-1, +1, ...", -alt))
    failed = []
    for what, p in good:
        try:
            env.execute(p, generator(cfg.seed, "check-good-policy"))
        except Exception as exc:  # noqa: BLE001 -- user code: any error is named
            failed.append(f"{what}: {type(exc).__name__}: {exc}")
    rep.require(
        "policy_acceptance",
        not failed,
        "raised on valid policies: " + "; ".join(failed),
        f"ran the corners and zeros of [-1, 1]^{dim} ({', '.join(w for w, _ in good)})",
    )


def _json_able(info: Any) -> bool:
    try:
        json.dumps(info, allow_nan=False)
    except (TypeError, ValueError):
        return False
    return True


def _valid_value(o: Outcome, dim: int) -> bool:
    v = o.value
    return (
        isinstance(v, tuple)
        and len(v) == dim
        and all(isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x) for x in v)
    )


def _random_outcomes(rep: CheckReport, env: Any, policies: np.ndarray, cfg: ContractConfig) -> list[Outcome]:
    """Execute the random policies; check and return the outcomes that are :class:`Outcome` of a known type
    and the right dimension; report the speed."""
    names = [s.name for s in env.spaces]
    dim = env.spaces[0].dim
    rng = generator(cfg.seed, "check-random-noise")
    outs, errors, not_outcome = [], [], Counter()
    spent = 0.0
    for i, p in enumerate(policies):
        t0 = time.perf_counter()
        try:
            o = env.execute(p, rng)
        except Exception as exc:  # noqa: BLE001 -- user code: any error is named
            errors.append(f"policy {i}: {type(exc).__name__}: {exc}")
            continue
        finally:
            spent += time.perf_counter() - t0
        if isinstance(o, Outcome):
            outs.append(o)
        else:
            not_outcome[type(o).__name__] += 1
    n = len(policies)
    if errors:
        rep.fail("execute", f"raised on {len(errors)} of {n} random valid policies (first: {errors[0]})")
    rep.require(
        "outcome_type",
        not not_outcome,
        f"returned {', '.join(f'{k} ({c}x)' for k, c in not_outcome.items())}, not sgim_repro.env.base.Outcome",
        f"{len(outs)} of {n} random policies gave an Outcome" + (" (the others raised)" if errors else ""),
    )
    unknown = Counter(o.kind for o in outs if o.kind not in names)
    rep.require(
        "outcome_kind",
        not unknown,
        f"outcome types not among the spaces ({', '.join(names)}): "
        + ", ".join(f"{k!r} ({c}x)" for k, c in unknown.most_common()),
        "types seen: " + ", ".join(f"{k} {c}" for k, c in Counter(o.kind for o in outs).most_common()),
    )
    lens = Counter(len(o.value) for o in outs if hasattr(o.value, "__len__") and len(o.value) != dim)
    rep.require(
        "outcome_dim",
        not lens,
        f"values of {', '.join(f'{k} numbers ({c}x)' for k, c in sorted(lens.items()))}; the spaces are {dim}-D",
        f"every value has {dim} numbers",
    )
    bad = [o for o in outs if not _valid_value(o, dim) and (not hasattr(o.value, "__len__") or len(o.value) == dim)]
    rep.require(
        "outcome_value",
        not bad,
        f"{len(bad)} value(s) are not a tuple of finite real numbers (first: {type(bad[0].value).__name__} "
        f"{bad[0].value!r})"
        if bad
        else "",
        "every value is a tuple of finite real numbers",
    )
    no_json = [o for o in outs if not isinstance(o.info, dict) or not _json_able(o.info)]
    rep.require(
        "outcome_info",
        not no_json,
        f"{len(no_json)} info(s) are not a JSON-able dict (first: {no_json[0].info!r:.80})" if no_json else "",
        "every info is a JSON-able dict"
        + (f" (keys: {', '.join(sorted(outs[0].info))})" if outs and outs[0].info else ""),
    )
    ran = n - len(errors)
    rep.values["movements_per_second"] = ran / max(spent, 1e-12) if ran else None
    rep.values["timed_movements"] = ran
    return [o for o in outs if o.kind in names and _valid_value(o, dim)]


def _bounds(rep: CheckReport, env: Any, outs: list[Outcome], n: int) -> None:
    if not outs:
        rep.warn("bounds", "not measured: no random policy gave a valid outcome (see the failures above)")
        return
    inside: dict[str, float] = {}
    ranges: dict[str, dict[str, list[float]]] = {}
    for s in env.spaces:
        mine = [o.value for o in outs if o.kind == s.name]
        k = sum(s.contains(v) for v in mine)
        inside[s.name] = k / n
        obs = (
            {lab: [min(v[j] for v in mine), max(v[j] for v in mine)] for j, lab in enumerate(s.labels)} if mine else {}
        )
        ranges[s.name] = obs
        seen = (
            "; observed "
            + ", ".join(
                f"{lab} {a:.3g}..{b:.3g} (bounds {lo:g}..{hi:g})"
                for (lab, (a, b)), lo, hi in zip(obs.items(), s.low, s.high, strict=True)
            )
            if obs
            else ""
        )
        msg = f"{k} of {n} random policies ({k / n:.1%}) land inside {s.name}'s bounds{seen}"
        if k:
            rep.passed(f"bounds.{s.name}", msg)
        else:
            rep.warn(f"bounds.{s.name}", msg + " (a type no random policy reaches has no random-policy benchmark)")
    rep.values["in_bounds_share"] = inside
    rep.values["observed_range"] = ranges
    if not any(inside.values()):
        rep.fail(
            "bounds",
            f"none of {n} random policies landed inside the bounds of any outcome type: the bounds miss what "
            "the environment reaches (the learner's interest regions and the benchmark live inside them)",
        )


def _determinism(
    rep: CheckReport,
    env: Any,
    policies: np.ndarray,
    cfg: ContractConfig,
    spec: str | None,
    options: Mapping[str, Any],
    subprocess_check: bool,
) -> None:
    rp = policies[: cfg.repeat_policies]
    if env.deterministic:
        first = [env.execute(p, generator(cfg.seed, "check-repeat-a")) for p in rp]
        again = [env.execute(p, generator(cfg.seed, "check-repeat-b")) for p in rp[::-1]][::-1]
        diff = [i for i, (a, b) in enumerate(zip(first, again, strict=True)) if _key(a) != _key(b)]
        rep.require(
            "deterministic_in_process",
            not diff,
            f"deterministic = True, but policy {diff[0] if diff else 0} gave {_show(first[diff[0]]) if diff else ''} "
            f"and then {_show(again[diff[0]]) if diff else ''} ({len(diff)} of {len(rp)} differ); declare "
            "deterministic = False and draw the noise from rng, or remove the hidden state",
            f"{len(rp)} policies executed twice (again in reverse order, another rng): equal bits",
        )
    else:
        same = [
            i
            for i, p in enumerate(rp)
            if _key(env.execute(p, generator(cfg.seed, f"check-seed-{i}")))
            != _key(env.execute(p, generator(cfg.seed, f"check-seed-{i}")))
        ]
        rep.require(
            "seeded_same_seed",
            not same,
            f"the same rng seed gave different outcomes for {len(same)} of {len(rp)} policies: the noise must come "
            "from the rng argument alone (no global np.random / random, no hidden state)",
            f"{len(rp)} policies, each executed twice with generators of the same seed: equal bits",
        )
        differ = sum(
            _key(env.execute(p, generator(cfg.seed, f"check-seed-{i}")))
            != _key(env.execute(p, generator(cfg.seed + 1, f"check-seed-{i}")))
            for i, p in enumerate(rp)
        )
        rep.require(
            "seeded_different_seeds",
            differ > 0,
            f"deterministic = False, but different rng seeds gave equal outcomes for all {len(rp)} policies: "
            "declare deterministic = True, or draw the noise from rng",
            f"different seeds gave different outcomes for {differ} of {len(rp)} policies",
        )
        _noise(rep, env, policies[0], cfg)
    name = "deterministic_across_processes" if env.deterministic else "seeded_across_processes"
    if not subprocess_check:
        rep.warn(name, "not compared (--no-subprocess)")
        return
    if spec is None:
        rep.warn(name, "not compared: the environment has no import path to rebuild it from")
        return
    dp = policies[: cfg.digest_policies]
    here = contract_digest(env, dp, cfg.seed)
    try:
        there = fresh_process_digest(spec, options, dp, cfg.seed, cfg.subprocess_timeout)
    except RuntimeError as exc:
        rep.fail(name, str(exc))
        return
    rep.values["outcome_digest"] = here
    rep.require(
        name,
        here == there,
        f"a fresh process gave other outcomes for the same {len(dp)} policies"
        + ("" if env.deterministic else " and rng seed")
        + " (state that differs between processes: hash order, process ids, time, files?)",
        f"a fresh python -P gave the same digest of {len(dp)} outcomes ({here[:12]})",
    )


def _noise(rep: CheckReport, env: Any, policy: np.ndarray, cfg: ContractConfig) -> None:
    outs = [env.execute(policy, generator(cfg.seed + k, "check-noise")) for k in range(cfg.noise_seeds)]
    kinds = Counter(o.kind for o in outs)
    kind = kinds.most_common(1)[0][0]
    space = next((s for s in env.spaces if s.name == kind), env.spaces[0])
    vals = [o.value for o in outs if o.kind == kind]
    std = {lab: statistics.pstdev(float(v[j]) for v in vals) for j, lab in enumerate(space.labels)}
    frac = {lab: std[lab] / (hi - lo) for lab, lo, hi in zip(space.labels, space.low, space.high, strict=True)}
    rep.values["noise"] = {
        "seeds": cfg.noise_seeds,
        "kinds": dict(kinds),
        "kind": kind,
        "std": std,
        "std_of_range": frac,
    }
    msg = (
        f"one random policy under {cfg.noise_seeds} seeds: std "
        + ", ".join(f"{lab} {std[lab]:.3g} ({frac[lab]:.2%} of its range)" for lab in space.labels)
        + f" over its {len(vals)} {kind} outcomes"
        + ("" if len(kinds) == 1 else "; types " + ", ".join(f"{k} {c}" for k, c in kinds.most_common()))
    )
    if len(kinds) == 1 and not any(std.values()):
        rep.warn("noise", msg + ": no noise measured for this policy")
    else:
        rep.passed("noise", msg)


def _trace(rep: CheckReport, env: Any, policy: np.ndarray, cfg: ContractConfig) -> None:
    try:
        o = env.execute(policy, generator(cfg.seed, "check-trace"), trace=True)
    except TypeError as exc:
        rep.fail(
            "trace", f"execute(policy, rng, trace=True) raised TypeError: {exc} (the protocol has a trace keyword)"
        )
        return
    plain = env.execute(policy, generator(cfg.seed, "check-trace"))
    if _key(o) != _key(plain):
        rep.fail("trace", f"trace=True changed the outcome: {_show(o)} instead of {_show(plain)}")
        return
    tr = getattr(o, "trace", None)
    if tr is None:
        rep.warn(
            "trace", "execute(..., trace=True) returns no Trace: the viewers cannot draw this environment's movements"
        )
        return
    if not isinstance(tr, Trace):
        rep.warn("trace", f"the trace is a {type(tr).__name__}, not sgim_repro.env.base.Trace")
        return
    shapes = {k: np.shape(getattr(tr, k)) for k in ("times", "joints", "ball", "ball_times")}
    t, j, b, bt = shapes.values()
    good = len(t) == 1 and len(j) == 3 and j[0] == t[0] and j[2] == 2 and len(b) == 2 and b[1] == 2 and bt == (b[0],)
    text = ", ".join(f"{k} {v}" for k, v in shapes.items())
    if good:
        rep.passed("trace", f"a Trace ({text}), same outcome as without")
    else:
        rep.warn(
            "trace", f"the Trace's shapes ({text}) are not times (n,), joints (n, J+1, 2), ball (m, 2), ball_times (m,)"
        )


def _answer_problem(d: Any, env: Any) -> str | None:
    missing = [a for a in ("index", "policy", "kind", "outcome") if not hasattr(d, a)]
    if missing:
        return f"the answer ({type(d).__name__}) lacks {', '.join(missing)} (see sgim_repro.env.teachers.Demo)"
    try:
        check_policy(d.policy, env.policy_dim)
    except PolicyError as exc:
        return f"its policy is not valid for this environment: {exc}"
    spaces = {s.name: s for s in env.spaces}
    if d.kind not in spaces:
        return f"its outcome type {d.kind!r} is not among {', '.join(spaces)}"
    v = tuple(d.outcome)
    if len(v) != spaces[d.kind].dim or not all(isinstance(x, numbers.Real) and math.isfinite(x) for x in v):
        return f"its outcome {v!r} is not {spaces[d.kind].dim} finite numbers"
    return None


def _teachers(rep: CheckReport, env: Any, teachers: Any, cfg: ContractConfig) -> None:
    try:
        teachers = tuple(teachers or ())
    except TypeError:
        rep.fail("teachers", f"teachers is a {type(teachers).__name__}, expected a sequence of Teacher")
        return
    if not teachers:
        rep.passed("teachers", "none (the social algorithms are refused in this world)")
        return
    rng = generator(cfg.seed, "check-teachers")
    for n, t in enumerate(teachers, 1):
        name = f"teacher_{n}"
        if not isinstance(t, Teacher):
            rep.fail(name, f"{type(t).__name__} lacks name or answer(request, rng) (see sgim_repro.env.base.Teacher)")
            continue
        problems, asked = [], 0
        for s in env.spaces:
            centre = s.denormalise([0.5] * s.dim)
            for req in (Request("mimicry", s, centre, rule="nearest"), Request("emulation", s, centre, rule="random")):
                asked += 1
                try:
                    why = _answer_problem(t.answer(req, rng), env)
                except Exception as exc:  # noqa: BLE001 -- user code: any error is named
                    why = f"answer raised {type(exc).__name__}: {exc}"
                if why:
                    problems.append(f"{req.request} of {s.name}: {why}")
        rep.require(
            name,
            not problems,
            f"{t.name}: " + "; ".join(problems[:3]),
            f"{t.name}: {asked} answers (mimicry and emulation in each type) are valid policies and outcomes",
        )


def check_contract(
    env: Any,
    *,
    spec: str | None,
    options: Mapping[str, Any] | None = None,
    teachers: Sequence[Any] | None = None,
    cfg: ContractConfig | None = None,
    subprocess_check: bool = True,
) -> CheckReport:
    """Check that ``env`` keeps the :class:`~sgim_repro.env.base.Environment` contract (section ``contract``).

    Checks, in order (each one :class:`CheckLine`; a failing ``protocol`` stops the rest):
    ``protocol`` (attributes); ``policy_refusal`` (wrong shape, NaN, inf, outside [-1, 1]: a ValueError,
    never run) and ``policy_acceptance`` (corners and zeros run); on ``random_policies`` uniform policies:
    ``execute`` (no exception), ``outcome_type``, ``outcome_kind``, ``outcome_dim``, ``outcome_value``
    (a tuple of finite reals), ``outcome_info`` (a JSON-able dict), ``bounds.<type>`` (share inside the
    bounds: a warning at 0%, ``bounds`` fails when it is 0% for every type); a deterministic environment:
    ``deterministic_in_process``, ``deterministic_across_processes``; a noisy one: ``seeded_same_seed``,
    ``seeded_different_seeds``, ``noise`` (the std per dimension of one policy under ``noise_seeds``
    seeds, stated), ``seeded_across_processes``; ``trace``; ``teachers`` or ``teacher_<n>``; ``speed``.

    Args:
        env: the environment.
        spec: its name or import path (rebuilt from it, with ``options``, in a fresh process); None: not compared.
        options: what :func:`build_env` rebuilds it from.
        teachers: its teachers; None: ``env.teachers`` if it has them.
        cfg: sample sizes.
        subprocess_check: compare with a fresh process.
    """
    cfg = cfg or ContractConfig()
    rep = CheckReport(section="contract")
    if not _protocol(rep, env, spec or type(env).__name__):
        return rep
    policies = generator(cfg.seed, "check-random").uniform(-1.0, 1.0, size=(cfg.random_policies, env.policy_dim))
    if teachers is None:
        teachers = getattr(env, "teachers", ())
    outs: list[Outcome] = []

    def guarded(name: str, fn, *args) -> None:
        try:
            fn(*args)
        except Exception as exc:  # noqa: BLE001 -- user code: named; the checks after it still run
            rep.fail(name, f"raised {type(exc).__name__}: {exc}")

    guarded("policy_refusal", _policy_checks, rep, env, cfg)
    guarded("execute", lambda: outs.extend(_random_outcomes(rep, env, policies, cfg)))
    guarded("bounds", _bounds, rep, env, outs, len(policies))
    det = "deterministic_in_process" if env.deterministic else "seeded_same_seed"
    guarded(det, _determinism, rep, env, policies, cfg, spec, options or {}, subprocess_check)
    guarded("trace", _trace, rep, env, policies[0], cfg)
    guarded("teachers", _teachers, rep, env, teachers, cfg)
    mps = rep.values.get("movements_per_second")
    if mps is not None:
        rep.passed("speed", f"{mps:,.0f} movements/s over {rep.values['timed_movements']} random movements (reported)")
    return rep
