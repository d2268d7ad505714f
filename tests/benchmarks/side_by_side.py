#!/usr/bin/env python3
"""granq against LAMMPS on the same configurations.

Driven by tests/benchmarks/lammps_side_by_side.sh, which installs LAMMPS, OpenMPI and numpy and
builds granq first. Two modes:

  side by side (default, or --quick): for each case, one random configuration of N equal
  charges (q = 1, number density 0.1, d = 1, T0 = 1, seed SEED) goes to a LAMMPS data file and
  to an inline granq spec; both codes run the same method for the same steps (fixed dt), LAMMPS
  on 2 MPI ranks and granq-sim on 2 threads, interleaved, REPS times; their forces at step 0
  are compared with a converged Ewald sum (granq EWALD at accuracy 1e-10, cross-checked once
  against LAMMPS ewald 1e-10), so that they are compared at the same *measured* error.

  --scaling: ms/step of granq-sim alone for N = 1e3 .. 1e6 and each solver, the fitted
  exponent, peak RSS; the table goes into README.md between the scaling-table markers.

Timing. LAMMPS: "Loop time of X on 2 procs for S steps" (setup, kspace tuning and the step-0
force excluded). granq-sim: its printed "S steps in X s" covers the stepping loop but also the
step-0 and final snapshots and the final checkpoint, which are large at big N; so each timed
granq measurement is two runs, S + 1 steps and 1 step, and ms/step = (X_{S+1} - X_1) / S, which
cancels that output (the raw printed figure is kept in the JSON results).
"""

import argparse
import datetime
import json
import math
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

DENSITY = 0.1  # number density n = N / L^3 (packing fraction n pi / 6 = 0.0524)
CHARGE = 1.0
TEMPERATURE = 1.0
DT = 0.001
SEED = 20240601


def box_length(n):
    return (n / DENSITY) ** (1.0 / 3.0)


def log(msg):
    print(msg, file=sys.stderr, flush=True)


class Failure(RuntimeError):
    pass


def run(cmd, env=None, cwd=None):
    """Runs cmd, returns (stdout, stderr); raises Failure with the tail of the output."""
    p = subprocess.run(cmd, env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                       text=True)
    if p.returncode != 0:
        raise Failure("command failed (%d): %s\n--- stdout\n%s\n--- stderr\n%s" %
                      (p.returncode, " ".join(cmd), p.stdout[-3000:], p.stderr[-3000:]))
    return p.stdout, p.stderr


def rms_error(force, reference):
    """(relative, absolute) RMS over particles of |F - F_ref|; relative to the RMS |F_ref|."""
    diff = np.sqrt(np.mean(np.sum((force - reference) ** 2, axis=1)))
    scale = np.sqrt(np.mean(np.sum(reference ** 2, axis=1)))
    return float(diff / scale), float(diff)


def real_space_forces(x, length, g, rc):
    """Ewald real-space forces q^2 (erfc(g r) / r + 2 g / sqrt(pi) exp(-g^2 r^2)) r_vec / r^2
    for pairs within rc < L/2 (nearest image), with the exact erfc."""
    erfc = np.vectorize(math.erfc)
    force = np.zeros_like(x)
    for i in range(len(x)):
        d = x[i] - x
        d -= length * np.round(d / length)
        r2 = np.sum(d * d, axis=1)
        mask = (r2 < rc * rc) & (r2 > 0)
        r = np.sqrt(r2[mask])
        scale = CHARGE * CHARGE * (erfc(g * r) / r + 2 * g / math.sqrt(math.pi) *
                                   np.exp(-g * g * r * r)) / (r * r)
        force[i] = np.sum(d[mask] * scale[:, None], axis=0)
    return force


def median_range(values):
    return statistics.median(values), min(values), max(values)


class Bench:
    def __init__(self, args):
        self.args = args
        self.granq_sim = os.path.abspath(args.granq_sim)
        self.work = os.path.abspath(args.workdir)
        os.makedirs(self.work, exist_ok=True)
        for name in os.listdir(self.work):  # caches of an earlier run: made afresh
            if re.fullmatch(r"(config_\d+\.npz|reference_\d+\.npy|data_\d+\.lmp)", name):
                os.remove(os.path.join(self.work, name))
        self.time_v = shutil.which("time") and os.path.exists("/usr/bin/time")
        self.configs = {}  # N -> (positions, velocities)
        self.initial_json = {}  # N -> '{"positions": [...], "velocities": [...]}'
        self.references = {}  # N -> reference forces (N x 3)
        self.loads = []  # 1-minute load average at each timed run (the machine is shared)
        self.lmp_env = dict(os.environ, OMP_NUM_THREADS="1")
        self.mpirun = ["mpirun"] + (["--allow-run-as-root"] if os.geteuid() == 0 else []) + \
            ["--bind-to", "none", "-np", str(args.ranks), args.lmp]

    def tmpdir(self, prefix):
        return tempfile.mkdtemp(prefix=prefix, dir=self.work)

    # ---------------------------------------------------------------- configurations

    def config(self, n):
        """One random configuration per N: granq's own initial state (random sequential
        addition, Maxwell-Boltzmann velocities at T0 with zero momentum), seed SEED."""
        if n in self.configs:
            return self.configs[n]
        cache = os.path.join(self.work, "config_%d.npz" % n)
        if os.path.exists(cache):
            data = np.load(cache)
            self.configs[n] = (data["x"], data["v"])
            return self.configs[n]
        d = self.tmpdir("config_")
        spec = {"name": "side-by-side-config", "particles": n, "boxLength": box_length(n),
                "charge": 0, "temperature": TEMPERATURE, "seed": SEED, "stop": {"steps": 0},
                "output": {"rdfEvery": 0}}
        path = os.path.join(d, "spec.json")
        with open(path, "w") as f:
            json.dump(spec, f)
        run([self.granq_sim, path, "--out", os.path.join(d, "run"), "--threads", "2", "--quiet"])
        xyz = os.path.join(d, "run", "snapshots", "step_000000000000.xyz")
        table = np.loadtxt(xyz, skiprows=2, usecols=range(1, 7))
        shutil.rmtree(d)
        x, v = table[:, 0:3].copy(), table[:, 3:6].copy()
        assert x.shape == (n, 3)
        np.savez(cache, x=x, v=v)
        self.configs[n] = (x, v)
        return self.configs[n]

    def initial(self, n):
        if n not in self.initial_json:
            x, v = self.config(n)
            # repr of a Python float round-trips exactly; JSON numbers are read back as doubles.
            self.initial_json[n] = ('{"positions": [' + ", ".join(map(repr, x.ravel().tolist())) +
                                    '], "velocities": [' +
                                    ", ".join(map(repr, v.ravel().tolist())) + ']}')
        return self.initial_json[n]

    def lammps_data(self, n):
        path = os.path.join(self.work, "data_%d.lmp" % n)
        if os.path.exists(path):
            return path
        x, v = self.config(n)
        L = box_length(n)
        lines = ["granq side-by-side configuration N=%d seed=%d" % (n, SEED), "",
                 "%d atoms" % n, "1 atom types", "",
                 "0 %.17g xlo xhi" % L, "0 %.17g ylo yhi" % L, "0 %.17g zlo zhi" % L, "",
                 "Masses", "", "1 1", "", "Atoms # charge", ""]
        lines += ["%d 1 %.17g %.17g %.17g %.17g" % (i + 1, CHARGE, *x[i]) for i in range(n)]
        lines += ["", "Velocities", ""]
        lines += ["%d %.17g %.17g %.17g" % (i + 1, *v[i]) for i in range(n)]
        with open(path + ".tmp", "w") as f:
            f.write("\n".join(lines) + "\n")
        os.rename(path + ".tmp", path)
        return path

    # ---------------------------------------------------------------- granq

    def granq_spec(self, n, method, accuracy, steps, inline=True):
        spec = {"name": "side-by-side", "particles": n, "boxLength": box_length(n),
                "charge": CHARGE, "temperature": TEMPERATURE, "seed": SEED,
                "coulomb": {"method": method}, "timeStep": DT, "stop": {"steps": steps},
                "output": {"telemetryEvery": max(1, steps), "rdfEvery": 0, "snapshotEvery": 0,
                           "checkpointEvery": 0}}
        if method != "MINIMUM_IMAGE":
            spec["coulomb"]["accuracy"] = accuracy
        text = json.dumps(spec)
        if inline:
            text = text[:-1] + ', "initial": ' + self.initial(n) + "}"
        return text

    def granq(self, n, method, accuracy, steps, forces=False, inline=True):
        """One granq-sim run. Returns dict(wall, ms_printed, params, rss_kib, forces)."""
        d = self.tmpdir("granq_")
        try:
            spec = os.path.join(d, "spec.json")
            with open(spec, "w") as f:
                f.write(self.granq_spec(n, method, accuracy, steps, inline))
            cmd = [self.granq_sim, spec, "--out", os.path.join(d, "run"), "--threads",
                   str(self.args.threads), "--quiet"]
            fpath = os.path.join(d, "forces.txt")
            if forces:
                cmd += ["--forces", fpath]
            if self.time_v:
                cmd = ["/usr/bin/time", "-v"] + cmd
            out, err = run(cmd)
            m = re.search(r"(\d+) steps in ([0-9.]+) s \(([0-9.]+) ms/step\)", out)
            if not m:
                raise Failure("no timing line in granq-sim output:\n" + out[-2000:])
            s, wall_s, ms = int(m.group(1)), float(m.group(2)), float(m.group(3))
            wall = ms * s / 1e3 if s > 0 else wall_s
            with open(os.path.join(d, "run", "run.json")) as f:
                params = json.load(f)["coulomb"]
            rss = None
            m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", err)
            if m:
                rss = int(m.group(1))
            result = {"wall": wall, "ms_printed": ms, "params": params, "rss_kib": rss}
            if forces:
                f = np.loadtxt(fpath)
                assert f.shape == (n, 4) and np.all(f[:, 0] == np.arange(1, n + 1))
                result["forces"] = f[:, 1:4]
            return result
        finally:
            shutil.rmtree(d, ignore_errors=True)

    def granq_timed(self, n, method, accuracy, steps, inline=True):
        """ms/step from an (S + 1)-step and a 1-step run (cancels the output at start and end)."""
        self.loads.append(os.getloadavg()[0])
        long = self.granq(n, method, accuracy, steps + 1, inline=inline)
        short = self.granq(n, method, accuracy, 1, inline=inline)
        ms = 1e3 * (long["wall"] - short["wall"]) / steps
        if ms <= 0:  # the short run hit a load spike: fall back to the printed upper bound
            log("    granq: 1-step run slower than the %d-step one; using the printed ms/step" %
                (steps + 1))
            ms = long["ms_printed"]
        return {"ms": ms,
                "ms_printed": long["ms_printed"], "rss_kib": max(long["rss_kib"] or 0,
                                                                 short["rss_kib"] or 0),
                "params": long["params"]}

    @staticmethod
    def granq_settings(p):
        if p["method"] == "minimum_image":
            return "minimum image"
        s = "alpha=%.4g rc=%.3g" % (p["alpha"], p["realCutoff"])
        if p["method"] == "ewald":
            s += " nmax=%d" % p["kCutoff"]
        else:
            s += " mesh=%d^3 order=%d" % (p["mesh"], p["assignmentOrder"])
        return s

    # ---------------------------------------------------------------- LAMMPS

    def lammps(self, n, style, accuracy, cutoff, steps, dump=False, exclude_pairs=False):
        """One LAMMPS run on `ranks` MPI ranks. style: cut | ewald | pppm. Returns dict(ms,
        params, forces)."""
        d = self.tmpdir("lammps_")
        try:
            data = self.lammps_data(n)
            lines = ["units lj", "atom_style charge", "boundary p p p",
                     "read_data %s" % data]
            if style == "cut":
                lines += ["pair_style coul/cut %.17g" % cutoff, "pair_coeff * *"]
            else:
                lines += ["pair_style coul/long %.17g" % cutoff, "pair_coeff * *",
                          "kspace_style %s %.6g" % (style, accuracy)]
            if exclude_pairs:
                lines += ["neigh_modify exclude type 1 1"]
            lines += ["neighbor 0.3 bin", "neigh_modify every 1 delay 0 check yes",
                      "timestep %.17g" % DT, "fix 1 all nve",
                      "thermo_style custom step temp pe", "thermo %d" % max(1, steps)]
            dump_path = os.path.join(d, "forces.dump")
            if dump:
                lines += ["run 0", "write_dump all custom %s id fx fy fz modify sort id "
                          "format float %%.17g" % dump_path]
            if steps > 0:
                lines += ["run %d" % steps]
            inp = os.path.join(d, "in.lmp")
            with open(inp, "w") as f:
                f.write("\n".join(lines) + "\n")
            logf = os.path.join(d, "log.lammps")
            run(self.mpirun + ["-in", inp, "-log", logf, "-screen", "none"], env=self.lmp_env,
                cwd=d)
            with open(logf) as f:
                text = f.read()
            result = {"params": self.lammps_params(text, style, cutoff)}
            if steps > 0:
                loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps",
                                   text)
                t, procs, s = loops[-1]
                assert int(s) == steps and int(procs) == self.args.ranks, loops[-1]
                result["ms"] = 1e3 * float(t) / steps
            if dump:
                f = np.loadtxt(dump_path, skiprows=9)
                assert f.shape == (n, 4) and np.all(f[:, 0] == np.arange(1, n + 1))
                result["forces"] = f[:, 1:4]
            return result
        finally:
            shutil.rmtree(d, ignore_errors=True)

    @staticmethod
    def lammps_params(text, style, cutoff):
        p = {"cutoff": cutoff}

        def grab(pattern, key, conv=float):
            m = re.search(pattern, text)
            if m:
                p[key] = conv(m.group(1))

        grab(r"G vector \(1/distance\) = ([0-9.eE+-]+)", "g_ewald")
        grab(r"estimated absolute RMS force accuracy = ([0-9.eE+-]+)", "estimated_abs")
        grab(r"grid = (\d+ \d+ \d+)", "grid", str)
        grab(r"stencil order = (\d+)", "order", int)
        grab(r"kxmax kymax kzmax\s*=\s*(\d+ \d+ \d+)", "kmax", str)
        return p

    @staticmethod
    def lammps_settings(style, p):
        if style == "cut":
            return "coul/cut rc=%.4g" % p["cutoff"]
        s = "coul/long rc=%.3g g=%.4g" % (p["cutoff"], p.get("g_ewald", float("nan")))
        if style == "pppm":
            s += " grid=%s order=%s" % (p.get("grid", "?").replace(" ", "x"), p.get("order", "?"))
        else:
            s += " kmax=%s" % p.get("kmax", "?").replace(" ", ",")
        return s

    # ---------------------------------------------------------------- reference

    def reference(self, n):
        if n not in self.references:
            cache = os.path.join(self.work, "reference_%d.npy" % n)
            if os.path.exists(cache):
                self.references[n] = np.load(cache)
            else:
                log("  reference: granq EWALD 1e-10, N=%d" % n)
                t0 = time.time()
                r = self.granq(n, "EWALD", 1e-10, 0, forces=True)
                log("    %.1f s, %s" % (time.time() - t0, self.granq_settings(r["params"])))
                np.save(cache, r["forces"])
                self.references[n] = r["forces"]
        return self.references[n]

    def cross_check(self, n):
        """The reference against LAMMPS ewald 1e-10 (largest cutoff below L/2), twice: as LAMMPS
        runs it (pair coul/long approximates erfc to ~1e-7 and tabulates it), and LAMMPS's
        k-space part alone (every pair excluded from the neighbour list) plus the real-space
        erfc sum at LAMMPS's g_ewald and cutoff computed here with libm's erfc."""
        ref = self.reference(n)
        rc = math.floor(box_length(n) / 2 - 0.5)
        full = self.lammps(n, "ewald", 1e-10, rc, 0, dump=True)
        kspace = self.lammps(n, "ewald", 1e-10, rc, 0, dump=True, exclude_pairs=True)
        real = real_space_forces(self.config(n)[0], box_length(n), kspace["params"]["g_ewald"],
                                 rc)
        rel, ab = rms_error(full["forces"], ref)
        rel_exact, ab_exact = rms_error(kspace["forces"] + real, ref)
        return {"n": n, "lammps": self.lammps_settings("ewald", full["params"]), "rel": rel,
                "abs": ab, "rel_exact_erfc": rel_exact, "abs_exact_erfc": ab_exact,
                "ref_rms": float(np.sqrt(np.mean(np.sum(ref ** 2, axis=1))))}

    # ---------------------------------------------------------------- one case

    def steps_for(self, ms):
        return int(min(self.args.max_steps, max(self.args.min_steps,
                                                round(1e3 * self.args.target / max(ms, 1e-3)))))

    def pilot(self, ms_of_steps):
        """ms/step from runs of 5, 50, 500 ... steps until one lasts 0.2 s, then once more at
        that length; the faster of the two (a load spike on the shared machine only slows)."""
        steps = self.args.min_steps
        while True:
            ms = ms_of_steps(steps)
            if ms * steps >= 200 or steps >= self.args.max_steps:
                return min(ms, ms_of_steps(steps))
            steps = min(self.args.max_steps, steps * 10)

    def scan_cutoffs(self, n, style, accuracy):
        """LAMMPS ms/step at each real-space cutoff, the faster of two passes over the list
        (each run about scan_target seconds; the second pass skips cutoffs more than 10 times
        slower than the fastest); returns (fastest cutoff, {rc: ms})."""
        half = box_length(n) / 2
        cutoffs = [rc for rc in self.args.cutoffs if rc <= half - 0.5]
        timings, steps = {}, {}
        for rc in cutoffs + cutoffs:
            if rc in steps and steps[rc] is None:
                continue  # failed in the first pass
            if rc in timings and timings[rc] > 10 * min(timings.values()):
                continue  # clearly not the fastest: no second run
            s = steps.get(rc) or self.args.min_steps
            try:
                ms = self.lammps(n, style, accuracy, rc, s)["ms"]
                if rc not in steps and s * ms < 0.5e3 * self.args.scan_target:
                    s = min(self.args.max_steps, int(1e3 * self.args.scan_target / max(ms, 1e-3)))
                    ms = self.lammps(n, style, accuracy, rc, s)["ms"]
            except Failure as e:
                log("    rc=%g: LAMMPS failed, skipped (%s)" % (rc, str(e).splitlines()[0]))
                steps[rc] = None
                continue
            steps[rc] = s
            timings[rc] = min(ms, timings.get(rc, ms))
            log("    LAMMPS %s rc=%g: %.3f ms/step (%d steps)" % (style, rc, ms, s))
        if not timings:
            raise Failure("LAMMPS %s failed at every cutoff for N=%d" % (style, n))
        best = min(timings, key=timings.get)
        return best, timings

    def match_granq(self, n, method, start, target, ref):
        """The loosest request start * 2^(k/4) (k integer, at most 16 * start) whose measured
        error is <= target (LAMMPS's): steps of 2 from start, then one of sqrt(2), then one of
        2^(1/4), so that granq's measured error ends within 2^(1/4) of LAMMPS's from below
        (as far as the measured error grows with the request) rather than up to 2x tighter."""
        tried = {}

        def measure(acc):
            if acc not in tried:
                r = self.granq(n, method, acc, 0, forces=True)
                tried[acc] = (rms_error(r["forces"], ref), r["params"])
                log("    granq %s request %.3g: measured %.3g" % (method, acc, tried[acc][0][0]))
            return tried[acc][0][0]

        acc = start
        if measure(acc) <= target:
            while acc * 2 <= 0.1 and measure(acc * 2) <= target and acc * 2 <= start * 16:
                acc *= 2
        else:
            while measure(acc) > target and acc / 2 >= 1e-10:
                acc /= 2
        if acc * 2 <= min(0.1, start * 16) and measure(acc * math.sqrt(2)) <= target:
            acc *= math.sqrt(2)
        if (acc * math.sqrt(2) <= min(0.1, start * 16) and
                measure(acc * 2 ** 0.25) <= target):
            acc *= 2 ** 0.25
        (rel, ab), params = tried[acc]
        return acc, rel, ab, params

    def case(self, name, n, method, lammps_accuracy):
        """One row pair of the table."""
        log("case %s N=%d" % (name, n))
        ref = self.reference(n)
        style = {"MINIMUM_IMAGE": "cut", "EWALD": "ewald", "PPPM": "pppm"}[method]
        row = {"case": name, "n": n, "method": method}
        if style == "cut":
            rc, scan = box_length(n) / 2, {}
        else:
            rc, scan = self.scan_cutoffs(n, style, lammps_accuracy)
        lmp = self.lammps(n, style, lammps_accuracy, rc, 0, dump=True)
        l_rel, l_abs = rms_error(lmp["forces"], ref)
        log("    LAMMPS best rc=%.4g, measured relative error %.3g" % (rc, l_rel))
        if style == "cut":
            g_acc = None
            g = self.granq(n, method, 1e-4, 0, forces=True)
            (g_rel, g_abs), g_params = rms_error(g["forces"], ref), g["params"]
        else:
            g_acc, g_rel, g_abs, g_params = self.match_granq(n, method, lammps_accuracy, l_rel,
                                                             ref)
        # Step count from a short pilot of each, the same for both codes.
        pilot_l = self.pilot(lambda s: self.lammps(n, style, lammps_accuracy, rc, s)["ms"])
        pilot_g = self.pilot(lambda s: self.granq_timed(n, method, g_acc or 1e-4, s)["ms"])
        steps = self.steps_for(max(pilot_l, pilot_g))
        log("    timing %d steps x %d repetitions (pilot: LAMMPS %.3g, granq %.3g ms/step)" %
            (steps, self.args.reps, pilot_l, pilot_g))
        l_ms, g_ms, g_printed = [], [], []
        for rep in range(self.args.reps):
            order = ("lammps", "granq") if rep % 2 == 0 else ("granq", "lammps")
            for code in order:
                if code == "lammps":
                    self.loads.append(os.getloadavg()[0])
                    l_ms.append(self.lammps(n, style, lammps_accuracy, rc, steps)["ms"])
                else:
                    g = self.granq_timed(n, method, g_acc or 1e-4, steps)
                    g_ms.append(g["ms"])
                    g_printed.append(g["ms_printed"])
            log("    rep %d: LAMMPS %.3f, granq %.3f ms/step" % (rep + 1, l_ms[-1], g_ms[-1]))
        row.update({
            "steps": steps, "scan": scan,
            "lammps": {"settings": self.lammps_settings(style, lmp["params"]),
                       "params": lmp["params"], "requested": lammps_accuracy if style != "cut"
                       else None, "rel": l_rel, "abs": l_abs, "ms": l_ms},
            "granq": {"settings": self.granq_settings(g_params), "params": g_params,
                      "requested": g_acc, "rel": g_rel, "abs": g_abs, "ms": g_ms,
                      "ms_printed": g_printed},
        })
        return row


# ---------------------------------------------------------------- side-by-side tables

def fmt_ms(values):
    med, lo, hi = median_range(values)
    return "%.4g (%.4g–%.4g)" % (med, lo, hi)


def side_by_side_table(rows, cross, meta):
    out = []
    out.append("## granq vs LAMMPS, side by side (%s)" % meta["date"])
    out.append("")
    out.append("%s; LAMMPS %s on %d MPI ranks, granq-sim (commit %s) --threads %d; generated "
               "by `tests/benchmarks/lammps_side_by_side.sh`; N equal charges q=1, "
               "number density 0.1, d=1, T0=1, seed %d, dt=%g; ms/step: median of %d "
               "(min–max), interleaved. Errors: RMS |F - F_ref| over particles at step 0, "
               "relative to RMS |F_ref| (%s); F_ref = granq EWALD at accuracy 1e-10." %
               (meta["machine"], meta["lammps_version"], meta["ranks"], meta["commit"],
                meta["threads"], SEED,
                DT, meta["reps"], "F_ref RMS = %.4f at N=1000" % cross["ref_rms"]
                if cross else "abs. in force units"))
    out.append("")
    if meta.get("load"):
        out.append("1-minute load average at the timed runs: median %.2g (%.2g–%.2g) on %d "
                   "cores; other work on the machine slows both codes, 2-thread and 2-rank "
                   "runs badly, so the ranges are wide." % (*median_range(meta["load"]),
                                                         os.cpu_count() or 0))
        out.append("")
    out.append("| case | N | code | settings | requested accuracy | measured rel. RMS error "
               "| abs. RMS error | steps | ms/step median (min–max) | speedup LAMMPS/granq "
               "(medians) | speedup (minima) |")
    out.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        lm, gq = r["lammps"], r["granq"]
        speedup = statistics.median(lm["ms"]) / statistics.median(gq["ms"])
        speedup_min = min(lm["ms"]) / min(gq["ms"])
        req_l = "%.0e (abs.)" % lm["requested"] if lm["requested"] else "–"
        req_g = "%.3g (rel. to OCP)" % gq["requested"] if gq["requested"] else "–"
        out.append("| %s | %d | LAMMPS | %s | %s | %.3g | %.3g | %d | %s | | |" %
                   (r["case"], r["n"], lm["settings"], req_l, lm["rel"], lm["abs"], r["steps"],
                    fmt_ms(lm["ms"])))
        out.append("| %s | %d | granq | %s | %s | %.3g | %.3g | %d | %s | **%.2f** | %.2f |" %
                   (r["case"], r["n"], gq["settings"], req_g, gq["rel"], gq["abs"], r["steps"],
                    fmt_ms(gq["ms"]), speedup, speedup_min))
    out.append("")
    scans = [r for r in rows if r["scan"]]
    if scans:
        out.append("LAMMPS real-space cutoff scan (ms/step, the faster of two runs, or one run "
                   "if over 10x the fastest; the fastest cutoff is used):")
        out.append("")
        for r in scans:
            best = min(r["scan"], key=r["scan"].get)
            out.append("- %s N=%d: " % (r["case"], r["n"]) + ", ".join(
                ("**rc=%g: %.4g**" if rc == best else "rc=%g: %.4g") % (rc, ms)
                for rc, ms in sorted(r["scan"].items())))
        out.append("")
    if cross:
        out.append("Reference cross-check, N=%d: granq EWALD 1e-10 vs LAMMPS ewald 1e-10 (%s): "
                   "RMS difference %.3g relative (%.3g absolute) as LAMMPS computes it (pair "
                   "coul/long approximates erfc, error ~1e-7); LAMMPS's k-space forces plus "
                   "the real-space sum with the exact erfc at its g and rc: %.3g relative "
                   "(%.3g absolute)." %
                   (cross["n"], cross["lammps"], cross["rel"], cross["abs"],
                    cross["rel_exact_erfc"], cross["abs_exact_erfc"]))
        out.append("")
    out.append("granq ms/step = (wall(S+1 steps) - wall(1 step)) / S, which removes the output "
               "granq-sim writes at the start and end (snapshots, checkpoint); LAMMPS: its loop "
               "time. granq also runs hard-sphere collision detection every step, LAMMPS does "
               "not (point charges only).")
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------- scaling

# (label, method, accuracy, exponent guessed for the prediction, skip sizes predicted slow)
SCALING_SOLVERS = [("minimum image", "MINIMUM_IMAGE", None, 2.0, True),
                   ("Ewald 1e-4", "EWALD", 1e-4, 1.5, True),
                   ("PPPM 1e-4", "PPPM", 1e-4, 1.1, False)]


def scaling(bench, args, meta):
    sizes = args.scaling_sizes
    results = []
    for label, method, acc, guess, may_skip in SCALING_SOLVERS:
        points, prev = {}, None
        cells = {}
        rss = None
        for n in sizes:
            predicted = prev[1] * (n / prev[0]) ** guess if prev else None
            if may_skip and predicted and predicted > 1e3 * args.max_step_seconds:
                cells[n] = "skipped (~%.0f s/step)" % (predicted / 1e3)
                log("scaling %s N=%d: skipped, about %.1f s/step" % (label, n, predicted / 1e3))
                continue
            if predicted and bench.steps_for(predicted) == args.min_steps:
                steps = args.min_steps  # long enough at the fewest steps: no pilot
            else:
                steps = bench.steps_for(bench.pilot(
                    lambda s: bench.granq_timed(n, method, acc, s, inline=False)["ms"]))
            log("scaling %s N=%d: %d steps x %d" % (label, n, steps, args.reps))
            ms, peak = [], 0
            for _ in range(args.reps):
                r = bench.granq_timed(n, method, acc, steps, inline=False)
                ms.append(r["ms"])
                peak = max(peak, r["rss_kib"] or 0)
            points[n] = ms
            rss = (n, peak)
            prev = (n, statistics.median(ms))
            cells[n] = "%.4g" % statistics.median(ms)
            log("    %s ms/step" % fmt_ms(ms))
        ns = sorted(points)
        exponent = None
        if len(ns) >= 2:
            lx = np.log(np.array(ns, dtype=float))
            ly = np.log(np.array([statistics.median(points[k]) for k in ns]))
            exponent = float(np.polyfit(lx, ly, 1)[0])
        results.append({"solver": label, "method": method, "accuracy": acc, "points": points,
                        "cells": cells, "exponent": exponent, "rss": rss})
    lines = ["granq-sim ms/step (median of %d, %d threads; %s; %s, commit %s), N equal "
             "charges q=1 at number density 0.1, T0=1, dt=%g; generated by "
             "`tests/benchmarks/lammps_side_by_side.sh --scaling`, not typed." %
             (args.reps, args.threads, meta["machine"], meta["date"], meta["commit"], DT), ""]
    if bench.loads:
        lines.append("1-minute load average at the timed runs: median %.2g (%.2g–%.2g) on %d "
                     "cores." % (*median_range(bench.loads), os.cpu_count() or 0))
        lines.append("")
    lines.append("| solver | " + " | ".join("N=%d" % n for n in sizes) +
                 " | fitted exponent | peak RSS at largest N |")
    lines.append("|---|" + "---|" * len(sizes) + "---|---|")
    for r in results:
        rss = "%.0f MiB (N=%d)" % (r["rss"][1] / 1024, r["rss"][0]) if r["rss"] and \
            r["rss"][1] else "–"
        lines.append("| %s | " % r["solver"] + " | ".join(r["cells"].get(n, "–") for n in sizes) +
                     " | %s | %s |" % ("%.2f" % r["exponent"] if r["exponent"] is not None
                                       else "–", rss))
    return "\n".join(lines) + "\n", results


def write_readme(readme, table, marker):
    begin, end = "<!-- %s:begin -->" % marker, "<!-- %s:end -->" % marker
    with open(readme) as f:
        text = f.read()
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise Failure("%s has no %s ... %s markers" % (readme, begin, end))
    text = text[:i + len(begin)] + "\n" + table + text[j:]
    with open(readme + ".tmp", "w") as f:
        f.write(text)
    os.rename(readme + ".tmp", readme)


# ---------------------------------------------------------------- main

def machine_meta(args):
    cpu = platform.processor() or "?"
    try:
        with open("/proc/cpuinfo") as f:
            m = re.search(r"model name\s*:\s*(.*)", f.read())
            cpu = m.group(1).strip() if m else cpu
    except OSError:
        pass
    commit = "?"
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, cwd=os.path.dirname(os.path.abspath(__file__))
                                ).stdout.strip() or "?"
    except OSError:
        pass
    version = "?"
    try:
        p = subprocess.run([args.lmp, "-h"], capture_output=True, text=True, timeout=60)
        m = re.search(r"Large-scale Atomic/Molecular Massively Parallel Simulator - (.*)",
                      p.stdout)
        version = m.group(1).strip() if m else "?"
    except (OSError, subprocess.SubprocessError):
        pass
    return {"machine": "%s, %d cores" % (cpu, os.cpu_count() or 0), "commit": commit,
            "date": datetime.date.today().isoformat(), "lammps_version": version,
            "ranks": args.ranks, "threads": args.threads, "reps": args.reps}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--granq-sim", required=True)
    ap.add_argument("--lmp", default="lmp")
    ap.add_argument("--workdir", required=True)
    ap.add_argument("--results", required=True, help="markdown file for the table")
    ap.add_argument("--readme", help="README.md whose table to replace (not with --quick)")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--scaling", action="store_true")
    ap.add_argument("--large", action="store_true", help="also N=216000 (PPPM)")
    ap.add_argument("--reps", type=int, default=None, help="default 3 (--quick: 1)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--ranks", type=int, default=2)
    ap.add_argument("--target", type=float, default=2.0, help="seconds per timed run")
    ap.add_argument("--scan-target", type=float, default=0.7, help="seconds per scan run")
    ap.add_argument("--max-step-seconds", type=float, default=5.0,
                    help="--scaling: skip sizes whose step would take longer")
    args = ap.parse_args()
    args.min_steps, args.max_steps = 5, 20000
    args.cutoffs = [2.5, 3, 3.5, 4, 5, 6, 7, 8, 9, 10]
    args.scaling_sizes = [1000, 8000, 64000, 216000, 1000000]
    if args.quick:
        args.reps, args.target, args.scan_target = args.reps or 1, 0.5, 0.3
        args.cutoffs = [3, 5]
        args.scaling_sizes = [1000, 8000]
    args.reps = args.reps or 3
    meta = machine_meta(args)
    bench = Bench(args)
    start = time.time()

    if args.scaling:
        table, results = scaling(bench, args, meta)
        print(table)
        with open(args.results, "w") as f:
            f.write(table)
        with open(os.path.splitext(args.results)[0] + ".json", "w") as f:
            json.dump({"meta": meta, "scaling": results}, f, indent=1, default=str)
        if args.readme and not args.quick:
            write_readme(args.readme, table, "scaling-table")
            log("updated %s" % args.readme)
        log("total %.0f s" % (time.time() - start))
        return

    if args.quick:
        cases = [("minimum image / coul/cut", 1000, "MINIMUM_IMAGE", None),
                 ("Ewald 1e-5", 1000, "EWALD", 1e-5),
                 ("PPPM 1e-4", 1000, "PPPM", 1e-4)]
    else:
        cases = [("minimum image / coul/cut", 1000, "MINIMUM_IMAGE", None),
                 ("Ewald 1e-5", 1000, "EWALD", 1e-5)]
        sizes = [8000, 64000] + ([216000] if args.large else [])
        for n in sizes:
            for acc in (1e-4, 1e-5):
                cases.append(("PPPM %.0e" % acc, n, "PPPM", acc))
    cross = bench.cross_check(1000)
    log("cross-check N=1000: granq EWALD 1e-10 vs LAMMPS ewald 1e-10: %.3g relative, with "
        "the exact erfc %.3g" % (cross["rel"], cross["rel_exact_erfc"]))
    rows = [bench.case(*c) for c in cases]
    meta["load"] = bench.loads
    table = side_by_side_table(rows, cross, meta)
    table += "\nTotal runtime of the script: %.0f s.\n" % (time.time() - start)
    print(table)
    with open(args.results, "w") as f:
        f.write(table)
    with open(os.path.splitext(args.results)[0] + ".json", "w") as f:
        json.dump({"meta": meta, "cross_check": cross, "rows": rows}, f, indent=1, default=str)
    log("wrote %s" % args.results)
    if args.readme and not args.quick:
        write_readme(args.readme, table.replace("## granq vs LAMMPS", "### granq vs LAMMPS"),
                     "lammps-table")
        log("updated %s" % args.readme)


if __name__ == "__main__":
    try:
        main()
    except Failure as e:
        log("side_by_side.py: %s" % e)
        sys.exit(1)
