#!/usr/bin/env python3
"""Agreement suite (issue 12): open-loop action programs in MuJoCo on PGMORL's own XMLs and in our
Rapier environments, compared step for step.

Setup (throwaway venv, never committed; nothing here needs the network once it exists):
    python3 -m venv /tmp/mjvenv && /tmp/mjvenv/bin/pip install mujoco numpy
    cargo build --release -p pgmorl-envs --bin agreement
    /tmp/mjvenv/bin/python scripts/agreement.py            # prints the markdown table, exits 0

Options: `--agreement BIN` (default: $CARGO_TARGET_DIR/release/agreement or target/release/agreement),
`--only ROBOT[,ROBOT]`, `--copies N` (perturbed MuJoCo copies, default 5), `--eps E` (their perturbation,
default 1e-6), `--samples N` (episodes per side and timestep for a departing case, default 30),
`--self-test DIV`, `--json FILE` (every row with its raw figures), `--rapier-contacts` (our robots with
rapier's own contacts and limits instead of MuJoCo's soft ones, their default; the physics of the
results committed before it became the default).

What it does, per (robot, program):
* MuJoCo: PGMORL's model (scripts/agreement-assets/, verbatim from mit-gfx/PGMORL; the Hopper's and
  Walker2d's `coordinate="global"` is converted to local coordinates at load time, since MuJoCo >= 2.3.4
  rejects it, and the Swimmer's removed `collision="predefined"` without contact pairs becomes
  `<flag contact="disable"/>`, the same thing: no contacts), PGMORL's deterministic reset (qpos0,
  qvel 0; the Humanoid, whose PGMORL reset adds U(±0.01) noise, starts there too), its frame skip,
  action clipping, objectives and termination rule (environments/*.py), horizon 500 (its TimeLimit;
  the Humanoid's is 1000, but every Humanoid case falls well before 500).
* Ours: the `agreement` binary (envs/src/bin/agreement.rs), `set_reset_noise(0, 0)`, the same actions.
  Actions are given in normalised units [-1, 1]; MuJoCo's ctrl is that times the Hopper's ctrl range
  (2, 2, 4), as our envs scale it.
* Sensitivity: N copies of the MuJoCo run from qpos0 + U(+-eps) on every position coordinate (not the
  Ant's and the Humanoid's quaternion), and one run at half the timestep (the same integrator, twice the
  frame skip). A copy departs at the first step where its torso (x, z), (x, y, z) for the Ant, (the
  centre of mass's x displacement, torso z) for the Humanoid, is more than 1 cm from the unperturbed
  run's (over the steps both ran): the table reports the first departure of the eps copies (the chaotic
  onset) and of the half-timestep run; "spread" is the range of episode lengths and objective sums over
  the unperturbed run and all its copies.
* Verdict:
  - No departure: PASS if the episode length is within max(10 %, spread) of MuJoCo's, and every
    objective sum is within max(10 % of |MuJoCo's|, spread, 0.01 per step) of MuJoCo's.
  - A departure (the case is chaotic, or MuJoCo's own truncation error moves it): PASS if over the
    window before the first departure every objective sum agrees by the same rule, and past it the
    outcome distributions agree: `--samples` episodes of ours from resets perturbed by U(+-eps)
    (`agreement --reset-noise`) against as many of MuJoCo's at each of its timestep, half and a quarter
    of it; our median episode length and every median objective sum must lie between MuJoCo's 25th and
    75th percentiles widened by 10 % (sums also by 0.01 per step), for each of them on which MuJoCo's
    three timesteps agree (each one's median inside every other's widened quartiles); one on which they
    do not is set by MuJoCo's truncation error, not its model, and is reported, not judged. The former
    rule (our one episode inside the spread widened by 10 %) is counted, not judged: 6 draws of a
    chaotic outcome say little.
  - `--self-test DIV` judges MuJoCo at timestep/DIV (8: outside the reference) in place of ours.
  The torso distance (max and mean |delta| over the compared window: before the first departure, or
  both episodes' common length) and x at the window's end are reported, not judged: the objective sums
  carry the alive bonus, which makes them lenient about speed.
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zlib

import numpy as np

ASSETS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "agreement-assets")
HORIZON = 500
DIVERGE = 0.01  # m: torso distance that marks the chaotic onset
REFERENCE_DIVS = (1, 2, 4)  # MuJoCo's timestep divided by these: the reference distribution of a departing case

# ---------------------------------------------------------------- PGMORL's environments (environments/*.py)


def hopper_step_rewards(before, after, init_qpos, ctrl, dt):
    others = 1.0 - 2e-4 * float(np.square(ctrl).sum())
    run = 1.5 * (after["qpos"][0] - before["qpos"][0]) / dt + others
    jump = 12.0 * (after["qpos"][1] - init_qpos[1]) + others
    return [run, jump]


def hopper_done(qpos):
    s = qpos
    return not (s[1] > 0.4 and all(abs(s[k]) < np.deg2rad(90) for k in (2, 3, 4, 5)))


def walker_step_rewards(before, after, init_qpos, ctrl, dt):
    return [(after["qpos"][0] - before["qpos"][0]) / dt + 1.0, 4.0 - float(np.square(ctrl).sum()) + 1.0]


def walker_done(qpos):
    h, ang = qpos[1], qpos[2]
    return not (0.8 < h < 2.0 and -1.0 < ang < 1.0)


def cheetah_step_rewards(before, after, init_qpos, ctrl, dt):
    run = min(4.0, (after["qpos"][0] - before["qpos"][0]) / dt) + 1.0
    return [run, 4.0 - float(np.square(ctrl).sum()) + 1.0]


def cheetah_done(qpos):
    return not abs(qpos[2]) < np.deg2rad(50)


def swimmer_step_rewards(before, after, init_qpos, ctrl, dt):
    return [(after["qpos"][0] - before["qpos"][0]) / dt, 0.3 - 0.15 * float(np.square(ctrl).sum())]


def ant_step_rewards(before, after, init_qpos, ctrl, dt):
    other = 1.0 - 0.5 * float(np.square(ctrl).sum())
    return [
        (after["torso"][0] - before["torso"][0]) / dt + other,
        (after["torso"][1] - before["torso"][1]) / dt + other,
    ]


def humanoid_step_rewards(before, after, init_qpos, ctrl, dt):
    # PGMORL's environments/humanoid.py: COM speed, and the raw control (`ctrl` here is the action
    # before MuJoCo's ±0.4 clamp; see Mj.run).
    return [1.25 * (after["com"][0] - before["com"][0]) / dt + 3.0, 3.0 - 4.0 * float(np.square(ctrl).sum()) + 3.0]


def humanoid_done(qpos):
    return bool(qpos[2] < 1.0 or qpos[2] > 2.0)


def never_done(qpos):
    return False


def ant_done(qpos):
    return not np.isfinite(qpos).all()


ROBOTS = {
    # name: xml, frame skip, ctrl scale, rewards, done, objective names, torso coordinates
    "hopper": dict(xml="hopper.xml", skip=5, scale=[2.0, 2.0, 4.0], rew=hopper_step_rewards, done=hopper_done,
                   objs=["speed", "height"]),
    "walker2d": dict(xml="walker2d.xml", skip=4, scale=[1.0] * 6, rew=walker_step_rewards, done=walker_done,
                     objs=["speed", "energy"]),
    "halfcheetah": dict(xml="half_cheetah.xml", skip=5, scale=[1.0] * 6, rew=cheetah_step_rewards,
                        done=cheetah_done, objs=["speed", "energy"]),
    "swimmer": dict(xml="swimmer.xml", skip=4, scale=[1.0] * 2, rew=swimmer_step_rewards, done=never_done,
                    objs=["speed", "energy"]),
    "ant": dict(xml="ant.xml", skip=5, scale=[1.0] * 8, rew=ant_step_rewards, done=ant_done,
                objs=["x_speed", "y_speed"]),
    # The Humanoid's actions are not clipped by PGMORL (MuJoCo clamps its ctrl to ±0.4) and its energy
    # objective reads them raw; its torso "coordinates" are the COM's x and the torso height.
    "humanoid": dict(xml="humanoid.xml", skip=5, scale=[1.0] * 17, rew=humanoid_step_rewards,
                     done=humanoid_done, objs=["speed", "energy"], raw_ctrl=True),
}

# Robots with a free root (a quaternion in qpos[3:7], hinges from qpos[7:]).
FREE_ROOT = ("ant", "humanoid")

# ---------------------------------------------------------------- programs (normalised actions in [-1, 1])


def constant(values):
    return lambda k, dt: list(values)


def sine(n, amp=0.8, hz=2.0):
    return lambda k, dt: [amp * math.sin(2 * math.pi * hz * k * dt + j * math.pi / 2) for j in range(n)]


def programs(robot, n):
    progs = [
        ("still", "zero action", constant([0.0] * n)),
        ("sine", "0.8 sin(2π·2 Hz·t + jπ/2)", sine(n)),
        ("half", "0.5 on every actuator", constant([0.5] * n)),
    ]
    if robot == "hopper":
        # PGMORL's Hopper joints are unlimited: the sustained torque is a foot kick (ctrl −4).
        progs.append(("kick", "foot −1 (ctrl −4), no limits exist", constant([0.0, 0.0, -1.0])))
        progs.append(("-half", "−0.5 on every actuator", constant([-0.5] * n)))
    elif robot == "walker2d":
        # +1 on thighs and knees presses both against their upper limit 0 (straight legs).
        progs.append(("limit", "+1 thighs and knees (upper limits 0)", constant([1.0, 1.0, 0.0, 1.0, 1.0, 0.0])))
        progs.append(("-half", "−0.5 on every actuator", constant([-0.5] * n)))
    elif robot == "halfcheetah":
        # −1 everywhere drives the back foot past its spring balance into its −0.4 limit, the front foot onto −0.5.
        progs.append(("limit", "−1 on every actuator (bfoot, ffoot at lower limits)", constant([-1.0] * n)))
        # A forward gait (envs/tests/planar.rs): MuJoCo runs 6.7 m in 200 steps from every perturbed reset.
        progs.append(("gait", "0.7 sin(0.5 k − 1.3 j), k = step", lambda k, dt: [0.7 * math.sin(0.5 * k - 1.3 * j)
                                                                            for j in range(n)]))
    elif robot == "swimmer":
        progs.append(("limit", "+1, −1 (both hinges held at ±100°)", constant([1.0, -1.0])))
    elif robot == "ant":
        progs.append(("limit", "+1 on every actuator (hips +30°, ankles at a limit)", constant([1.0] * n)))
    elif robot == "humanoid":
        # MuJoCo clamps the Humanoid's ctrl to ±0.4, so `half` is already saturated: 10–120 N·m
        # against springs of 1–20 N·m/rad, which drives most hinges into a limit. `low` stays inside
        # the control range; `-limit` saturates the other way.
        progs.append(("low", "0.2 on every actuator (inside ctrlrange ±0.4)", constant([0.2] * n)))
        progs.append(("-limit", "−1 on every actuator (ctrl −0.4: hinges at their other limits)",
                      constant([-1.0] * n)))
    return progs


# ---------------------------------------------------------------- MuJoCo side


def _vec(s):
    return np.array([float(x) for x in s.split()])


def _fmt(v):
    return " ".join(repr(round(float(x), 12)) for x in v)


def load_xml(name):
    """PGMORL's XML, made loadable by current MuJoCo without changing the model (see the docstring)."""
    root = ET.parse(os.path.join(ASSETS, name)).getroot()
    comp = root.find("compiler")
    if comp is not None and comp.get("coordinate") == "global":
        del comp.attrib["coordinate"]

        def walk(el, parent_pos):
            for body in el.findall("body"):
                if any(body.get(a) for a in ("quat", "euler", "axisangle", "xyaxes", "zaxis")):
                    raise ValueError("rotated body in a global-coordinate model")
                p = _vec(body.get("pos", "0 0 0"))
                body.set("pos", _fmt(p - parent_pos))
                for child in list(body):
                    if child.tag in ("joint", "site", "camera", "geom") and child.get("pos"):
                        child.set("pos", _fmt(_vec(child.get("pos")) - p))
                    if child.tag == "geom" and child.get("fromto"):
                        child.set("fromto", _fmt(_vec(child.get("fromto")) - np.concatenate([p, p])))
                walk(body, p)

        walk(root.find("worldbody"), np.zeros(3))
    opt = root.find("option")
    if opt is not None and opt.get("collision") == "predefined":
        del opt.attrib["collision"]
        if root.find("contact") is None:
            flag = ET.SubElement(opt, "flag")
            flag.set("contact", "disable")
    return ET.tostring(root, encoding="unicode")


class Mj:
    def __init__(self, robot):
        import mujoco

        self.mujoco = mujoco
        self.cfg = ROBOTS[robot]
        self.robot = robot
        self.model = mujoco.MjModel.from_xml_string(load_xml(self.cfg["xml"]))
        self.dt = self.model.opt.timestep * self.cfg["skip"]
        self.torso = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "torso")
        # The Humanoid's x is its COM's displacement from qpos0 (ours integrates its speed objective).
        d0 = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, d0)
        self.com0 = self.com(d0)
        self._refined = {}

    def com(self, d):
        m = self.model.body_mass
        return (m[:, None] * d.xipos).sum(axis=0) / m.sum()

    def state(self, d):
        return {"qpos": d.qpos.copy(), "torso": d.xpos[self.torso].copy(), "com": self.com(d)}

    def torso_pos(self, d):
        if self.robot == "ant":
            return d.xpos[self.torso].copy()
        if self.robot == "humanoid":
            return np.array([self.com(d)[0] - self.com0[0], d.qpos[2]])
        return np.array([d.qpos[0], d.qpos[1]])

    def refined(self, div):
        """The model at timestep/`div` (the same integrator; `div` times the frame skip keeps the control
        period), cached."""
        if div not in self._refined:
            m = self.mujoco.MjModel.from_xml_string(load_xml(self.cfg["xml"]))
            m.opt.timestep = self.model.opt.timestep / div
            self._refined[div] = m
        return self._refined[div]

    def run(self, actions, perturb=None, div=1):
        """One episode; `perturb` is added to qpos0 (after which the Ant's quaternion is renormalised);
        `div` > 1 runs the model at timestep/div with div times the frame skip."""
        m, mj = (self.model if div == 1 else self.refined(div)), self.mujoco
        skip = self.cfg["skip"] * div
        d = mj.MjData(m)
        d.qpos[:] = m.qpos0
        d.qvel[:] = 0.0
        if perturb is not None:
            d.qpos[:] += perturb
        mj.mj_forward(m, d)
        init_qpos = m.qpos0.copy()
        scale = np.array(self.cfg["scale"])
        lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
        rewards, torso = [], []
        for k in range(HORIZON):
            raw = np.clip(np.array(actions[k]), -1.0, 1.0) * scale
            ctrl = np.clip(raw, lo, hi)
            before = self.state(d)
            d.ctrl[:] = ctrl
            for _ in range(skip):
                mj.mj_step(m, d)
            after = self.state(d)
            rewards.append(self.cfg["rew"](before, after, init_qpos, raw if self.cfg.get("raw_ctrl") else ctrl,
                                           self.dt))
            torso.append(self.torso_pos(d))
            if self.cfg["done"](np.concatenate([d.qpos, d.qvel]) if self.robot == "ant" else d.qpos):
                break
        return np.array(rewards), np.array(torso)


# ---------------------------------------------------------------- our side


def run_ours(binary, robot, actions, mujoco_contacts=True, noise=None):
    """One `agreement` run (one episode at most): its JSON line per step. `noise`: `(eps, seed)`, a reset
    perturbed by U(±eps) on every position coordinate but a free root's quaternion."""
    text = "\n".join(" ".join(repr(float(a)) for a in row) for row in actions) + "\n"
    extra = ["--rapier-contacts"] if not mujoco_contacts else []
    if noise is not None:
        extra += ["--reset-noise", repr(float(noise[0])), "--seed", str(noise[1])]
    p = subprocess.run([binary, "--env", robot] + extra, input=text, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"{binary} --env {robot}: exit {p.returncode}: {p.stderr.strip()}")
    return [json.loads(line) for line in p.stdout.splitlines()]


def ours(binary, robot, actions, mujoco_contacts=True, noise=None):
    rewards, torso = [], []
    for row in run_ours(binary, robot, actions, mujoco_contacts, noise):
        rewards.append([math.nan if r is None else r for r in row["r"]])
        pos = [math.nan if v is None else v for v in row["pos"]]
        torso.append(pos if robot in FREE_ROOT else pos[:2])
    return np.array(rewards), np.array(torso)


# ---------------------------------------------------------------- comparison


def onset(nominal, copies):
    """First step (1-based) at which a copy's torso is more than DIVERGE from the nominal one (over the
    steps both ran), or None. Copies that only end a step or two apart count into the spread instead."""
    first = None
    for tr in copies:
        n = min(len(nominal), len(tr))
        far = np.nonzero(np.linalg.norm(tr[:n] - nominal[:n], axis=1) > DIVERGE)[0]
        if len(far) and (first is None or int(far[0]) + 1 < first):
            first = int(far[0]) + 1
    return first


def sum_tol(mj_sum, spread, steps):
    return max(0.1 * abs(mj_sum), spread, 0.01 * steps)


def compare(robot, prog, desc, mj, binary, copies, eps, mujoco_contacts=True, samples=30, self_test=None):
    """One case. `self_test`: a timestep divisor; "ours" is then MuJoCo itself at timestep/self_test."""
    n_act = mj.model.nu
    actions = [prog(k, mj.dt) for k in range(HORIZON)]
    r_mj, x_mj = mj.run(actions)
    # Each case draws its own perturbations, so adding or removing a case changes no other row.
    case = zlib.crc32(f"{robot}/{desc[0]}".encode())
    rng = np.random.default_rng([12, case])

    def draw(gen):
        dq = gen.uniform(-eps, eps, size=mj.model.nq)
        if robot in FREE_ROOT:
            dq[3:7] = 0.0  # the root quaternion stays exact
        return dq

    perturbed = [mj.run(actions, draw(rng)) for _ in range(copies)]
    halved = mj.run(actions, div=2)
    if self_test:
        r_rs, x_rs = mj.run(actions, div=self_test)
        own = np.random.default_rng([13, case])

        def our_sample(_k):
            return mj.run(actions, draw(own), div=self_test)
    else:
        r_rs, x_rs = ours(binary, robot, actions, mujoco_contacts)

        def our_sample(k):
            return ours(binary, robot, actions, mujoco_contacts, (eps, k))
    assert r_rs.shape[1] == r_mj.shape[1] and n_act == len(actions[0])

    chaos = onset(x_mj, [t for _, t in perturbed])
    coarse = onset(x_mj, [halved[1]])
    sensitive = min((o for o in (chaos, coarse) if o is not None), default=None)
    runs = [(r_mj, x_mj)] + perturbed + [halved]
    lens = [len(r) for r, _ in runs]
    sums = np.array([r.sum(axis=0) for r, _ in runs])
    len_lo, len_hi = min(lens), max(lens)
    s_lo, s_hi = sums.min(axis=0), sums.max(axis=0)
    L_mj, L_rs = len(r_mj), len(r_rs)
    S_mj, S_rs = r_mj.sum(axis=0), r_rs.sum(axis=0)

    # compared window: before the first departure (the onset step itself excluded), else the common length
    win = min(L_mj, L_rs) if sensitive is None else min(sensitive - 1, L_mj, L_rs)
    if win > 0:
        d = np.linalg.norm(x_rs[:win] - x_mj[:win], axis=1)
        dmax, dmean = float(d.max()), float(d.mean())
        xw_mj, xw_rs = float(x_mj[win - 1][0]), float(x_rs[win - 1][0])
    else:
        dmax = dmean = xw_mj = xw_rs = float("nan")

    checks, spread_rule, dist = [], None, None
    if sensitive is None:
        checks.append(abs(L_rs - L_mj) <= max(0.1 * L_mj, len_hi - len_lo))
        for i in range(len(S_mj)):
            checks.append(abs(S_rs[i] - S_mj[i]) <= sum_tol(S_mj[i], s_hi[i] - s_lo[i], L_mj))
    else:
        w_mj, w_rs = r_mj[:win].sum(axis=0), r_rs[:win].sum(axis=0)
        for i in range(len(S_mj)):
            checks.append(win > 0 and abs(w_rs[i] - w_mj[i]) <= sum_tol(w_mj[i], 0.0, win))
        # The former rule, reported only: our one episode inside the range of MuJoCo's few.
        spread_rule = [len_lo - 0.1 * len_lo <= L_rs <= len_hi + 0.1 * len_hi]
        for i in range(len(S_mj)):
            pad = max(0.1 * max(abs(s_lo[i]), abs(s_hi[i])), 0.01 * L_mj)
            spread_rule.append(s_lo[i] - pad <= S_rs[i] <= s_hi[i] + pad)
        spread_rule = bool(all(spread_rule))
        # Past the departure an episode is one draw from a distribution: compare distributions. MuJoCo's
        # is what it gives itself under negligible numerical changes: `samples` episodes from resets
        # perturbed by U(±eps) at each of its timestep, half and a quarter of it (REFERENCE_DIVS);
        # ours, `samples` episodes from perturbed resets.
        by_div = {1: perturbed + [mj.run(actions, draw(rng)) for _ in range(max(0, samples - copies))]}
        for div in REFERENCE_DIVS[1:]:
            by_div[div] = [mj.run(actions, draw(rng), div=div) for _ in range(samples)]
        our_runs = [our_sample(k) for k in range(samples)]

        def outcome(rs):
            return np.array([[len(r)] + list(r.sum(axis=0)) for r, _ in rs], dtype=float)

        def band(o):
            """Each column's quartiles and its band: the interquartile range widened by 10 % (sums also
            by 0.01 per step)."""
            q = np.percentile(o, [25, 50, 75], axis=0)
            bands = []
            for i in range(o.shape[1]):
                pad = max(0.1 * max(abs(q[0][i]), abs(q[2][i])), 0.0 if i == 0 else 0.01 * L_mj)
                bands.append((q[0][i] - pad, q[2][i] + pad))
            return q, bands

        per_div = {div: band(outcome(rs)) for div, rs in by_div.items()}
        o_mj, o_rs = outcome([r for rs in by_div.values() for r in rs]), outcome(our_runs)
        q_mj, bands = band(o_mj)
        med_rs = np.median(o_rs, axis=0)
        # An outcome is decided by the model only where MuJoCo's own timesteps agree on it: each one's
        # median inside every other's band. Where they do not, MuJoCo's truncation error sets it, and
        # only the window is judged.
        def agree(i):
            return all(other[1][i][0] <= mine[0][1][i] <= other[1][i][1]
                       for a, mine in per_div.items() for b, other in per_div.items() if a != b)

        converged = [agree(i) for i in range(o_mj.shape[1])]
        for i in range(o_mj.shape[1]):
            if converged[i]:
                checks.append(bands[i][0] <= med_rs[i] <= bands[i][1])
        dist = {"samples": samples, "mujoco_episodes": len(o_mj), "mujoco_quartiles": q_mj.tolist(),
                "mujoco_medians_by_timestep": {f"dt/{div}": per_div[div][0][1].tolist() for div in per_div},
                "converged": converged, "ours_median": med_rs.tolist(),
                "ours_quartiles": np.percentile(o_rs, [25, 50, 75], axis=0).tolist()}
    return {
        "robot": robot,
        "program": desc[0],
        "description": desc[1],
        "steps_mujoco": L_mj,
        "steps_mujoco_spread": [len_lo, len_hi],
        "steps_ours": L_rs,
        "objectives": ROBOTS[robot]["objs"],
        "sums_mujoco": S_mj.tolist(),
        "sums_mujoco_spread": [s_lo.tolist(), s_hi.tolist()],
        "sums_ours": S_rs.tolist(),
        "steps_half_timestep": len(halved[0]),
        "sums_half_timestep": halved[0].sum(axis=0).tolist(),
        "chaotic_onset": chaos,
        "timestep_onset": coarse,
        "window": win,
        "torso_dist_max": dmax,
        "torso_dist_mean": dmean,
        "x_window_end_mujoco": xw_mj,
        "x_window_end_ours": xw_rs,
        "distribution": dist,
        "spread_rule_pass": spread_rule,
        "pass": bool(all(checks)),
    }


# ---------------------------------------------------------------- energy check (--energy)


def burst_actions(n_act, steps, seed):
    """Bursts of 10 uniform random actions, each followed by 40 zero actions (as envs/tests/invariants.rs)."""
    rng = np.random.default_rng(seed)
    return [list(rng.uniform(-1.0, 1.0, n_act)) if k % 50 < 10 else [0.0] * n_act for k in range(steps)]


def largest_unpaid(episodes, skip=0):
    """Largest rise of E − W (mechanical energy minus motor work) within an episode, over its steps
    from step `skip` on."""
    worst = 0.0
    for balances in episodes:
        floor = math.inf
        for b in balances[skip:]:
            floor = min(floor, b)
            worst = max(worst, b - floor)
    return worst


def mujoco_balances(mj, actions):
    """E − W after each control step of MuJoCo's robot, episodes reset on termination and at the horizon."""
    import copy

    m, mujoco = mj.model, mj.mujoco
    m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    scale = np.array(mj.cfg["scale"])
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    episodes, k = [], 0
    while k < len(actions):
        d = mujoco.MjData(m)
        d.qpos[:] = m.qpos0
        mujoco.mj_forward(m, d)
        work, balances = 0.0, []
        for _ in range(HORIZON):
            if k >= len(actions):
                break
            d.ctrl[:] = np.clip(np.clip(np.array(actions[k]), -1.0, 1.0) * scale, lo, hi)
            k += 1
            for _ in range(mj.cfg["skip"]):
                q0 = d.qpos.copy()
                mujoco.mj_step(m, d)
                # qfrc_actuator of this step (constant ctrl) times the step's displacement; the planar
                # models' qpos and qvel have the same layout, the Ant's motors drive its hinges only
                # (qpos[7:], qvel[6:]).
                if mj.robot in FREE_ROOT:
                    work += float(d.qfrc_actuator[6:] @ (d.qpos[7:] - q0[7:]))
                else:
                    work += float(d.qfrc_actuator @ (d.qpos - q0))
            probe = copy.copy(d)
            mujoco.mj_forward(m, probe)
            balances.append(float(probe.energy[0] + probe.energy[1]) - work)
            if mj.cfg["done"](np.concatenate([d.qpos, d.qvel]) if mj.robot == "ant" else d.qpos):
                break
        episodes.append(balances)
    return episodes


def our_balances(binary, robot, actions, mujoco_contacts):
    """The same for ours, one `agreement` run per episode."""
    episodes, k = [], 0
    while k < len(actions):
        rows = run_ours(binary, robot, actions[k:k + HORIZON], mujoco_contacts)
        episodes.append([r["e"][0] + r["e"][1] - r["e"][2] for r in rows])
        k += len(rows)
    return episodes


def energy_check(binary, robots, steps, seed):
    print(f"Largest unpaid energy gain (J) within an episode, {steps} control steps of random bursts "
          f"(10 uniform actions, 40 zero), seed {seed}, deterministic resets")
    print()
    print("| robot | MuJoCo | ours, rapier's contacts | ours, MuJoCo's soft contacts |")
    print("| --- | --- | --- | --- |")
    for robot in robots:
        if robot not in ("hopper", "walker2d", "halfcheetah", "ant", "humanoid"):
            continue
        mj = Mj(robot)
        actions = burst_actions(mj.model.nu, steps, seed)
        # The Ant's reset puts its ankles 30° outside their ranges; the first steps release the
        # limits' stored energy (as in envs/tests/invariants.rs, which skips 20 steps too).
        skip = 20 if robot == "ant" else 0
        cells = [largest_unpaid(mujoco_balances(mj, actions), skip)]
        for contacts in (False, True):
            cells.append(largest_unpaid(our_balances(binary, robot, actions, contacts), skip))
        print(f"| {robot} | " + " | ".join(f"{c:.3g}" for c in cells) + " |")


def fmt_range(lo, hi, digits=1):
    if abs(hi - lo) < 0.5 * 10 ** (-digits):
        return ""
    return f" [{lo:.{digits}f}, {hi:.{digits}f}]"


def print_table(rows):
    print("| robot | program | steps MuJoCo [spread] / ours | objective sums MuJoCo [spread] / ours "
          "| departs from: ±eps / dt/2 | window | torso Δ max / mean (m) | x at window end MuJoCo / ours (m) "
          "| past the departure: median MuJoCo [quartiles] (N at each of dt, dt/2, dt/4) / ours (N) | verdict |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        lo, hi = r["steps_mujoco_spread"]
        steps = f"{r['steps_mujoco']}{fmt_range(lo, hi, 0) if lo != hi else ''} / {r['steps_ours']}"
        objs = []
        for i, name in enumerate(r["objectives"]):
            slo, shi = r["sums_mujoco_spread"][0][i], r["sums_mujoco_spread"][1][i]
            objs.append(f"{name} {r['sums_mujoco'][i]:.1f}{fmt_range(slo, shi)} / {r['sums_ours'][i]:.1f}")
        dist = r["distribution"]
        if dist is None:
            spread = ""
        else:
            q, med = dist["mujoco_quartiles"], dist["ours_median"]
            names = ["steps"] + r["objectives"]
            digits = [0] + [1] * len(r["objectives"])
            by = list(dist["mujoco_medians_by_timestep"].values())

            def cell(i, n, g):
                if dist["converged"][i]:
                    return f"{n} {q[1][i]:.{g}f} [{q[0][i]:.{g}f}, {q[2][i]:.{g}f}] / {med[i]:.{g}f}"
                medians = ", ".join(f"{m[i]:.{g}f}" for m in by)
                return f"{n} not converged (MuJoCo's medians {medians}) / {med[i]:.{g}f}"

            spread = f"N = {dist['samples']}: " + "; ".join(
                cell(i, n, g) for i, (n, g) in enumerate(zip(names, digits)))
        departs = f"{r['chaotic_onset'] or '–'} / {r['timestep_onset'] or '–'}"
        verdict = "PASS" if r["pass"] else "**FAIL**"
        print(f"| {r['robot']} | {r['program']} | {steps} | {'; '.join(objs)} | {departs} | {r['window']} "
              f"| {r['torso_dist_max']:.3f} / {r['torso_dist_mean']:.3f} "
              f"| {r['x_window_end_mujoco']:.2f} / {r['x_window_end_ours']:.2f} | {spread} | {verdict} |")


def default_binary():
    target = os.environ.get("CARGO_TARGET_DIR") or os.path.join(os.path.dirname(ASSETS), "..", "target")
    return os.path.join(target, "release", "agreement")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--agreement", default=default_binary(), help="the agreement binary")
    ap.add_argument("--only", help="comma-separated robots (default: all)")
    ap.add_argument("--copies", type=int, default=5)
    ap.add_argument("--eps", type=float, default=1e-6)
    ap.add_argument("--samples", type=int, default=30,
                    help="perturbed episodes of ours, and of MuJoCo per timestep, for the cases that depart "
                         "(default 30)")
    ap.add_argument("--self-test", type=int, metavar="DIV",
                    help="judge MuJoCo itself at timestep/DIV in place of ours (the suite's own check)")
    ap.add_argument("--json", help="also write every row to this JSON file")
    ap.add_argument("--rapier-contacts", action="store_true",
                    help="our planar robots with rapier's contacts instead of MuJoCo's soft contact model, "
                         "the default (PlanarEnv::set_mujoco_contacts)")
    ap.add_argument("--energy", action="store_true",
                    help="instead of the agreement table: the largest energy gain not done by the motors, "
                         "MuJoCo against ours with both contact models (robots with contacts)")
    ap.add_argument("--energy-steps", type=int, default=5000)
    args = ap.parse_args()
    binary = os.path.abspath(args.agreement)
    json_path = os.path.abspath(args.json) if args.json else None
    if not os.path.exists(binary):
        print(f"agreement.py: {binary} not found; build it: cargo build --release -p pgmorl-envs --bin agreement",
              file=sys.stderr)
        return 2
    import mujoco

    robots = args.only.split(",") if args.only else list(ROBOTS)
    unknown = [r for r in robots if r not in ROBOTS]
    if unknown:
        print(f"agreement.py: unknown robots {unknown}; valid: {list(ROBOTS)}", file=sys.stderr)
        return 2
    # MuJoCo writes MUJOCO_LOG.TXT into the working directory on model warnings; keep it out of the repo.
    os.chdir(tempfile.gettempdir())
    if args.energy:
        energy_check(binary, robots, args.energy_steps, 1)
        return 0
    rows = []
    for robot in robots:
        mj = Mj(robot)
        for name, desc, prog in programs(robot, mj.model.nu):
            rows.append(compare(robot, prog, (name, desc), mj, binary, args.copies, args.eps,
                                not args.rapier_contacts, args.samples, args.self_test))
    contacts = "rapier's contacts" if args.rapier_contacts else "MuJoCo's soft contacts"
    us = f"MuJoCo at timestep/{args.self_test} in place of ours" if args.self_test else f"ours with {contacts}"
    print(f"MuJoCo {mujoco.__version__}; PGMORL XMLs; horizon {HORIZON}; {args.copies} copies at ±{args.eps:g} "
          f"and one at half the timestep; where a copy departs, {args.samples} perturbed episodes of ours against "
          f"{args.samples} of MuJoCo at each of its timestep, half and a quarter of it; {us}")
    print()
    print_table(rows)
    n_pass = sum(r["pass"] for r in rows)
    print()
    print(f"{n_pass} of {len(rows)} cases pass.")
    old = [r for r in rows if r["spread_rule_pass"] is not None]
    if old:
        print(f"(Of the {len(old)} cases that depart, {sum(r['spread_rule_pass'] for r in old)} would also pass the "
              "former rule: the one unperturbed episode inside the range of MuJoCo's copies, widened by 10 %.)")
    if json_path:
        with open(json_path, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
