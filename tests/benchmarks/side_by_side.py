#!/usr/bin/env python3
"""granq against LAMMPS and GROMACS on the same configurations.

Driven by tests/benchmarks/lammps_side_by_side.sh, which installs LAMMPS, OpenMPI, GROMACS and
numpy and builds granq first. Two modes:

  side by side (default, or --quick): for each case, one random configuration of N equal
  charges (q = 1, number density 0.1, d = 1, T0 = 1, seed SEED) goes to a LAMMPS data file, a
  GROMACS .gro/.top and an inline granq spec; the codes run the same method for the same steps
  (fixed dt), LAMMPS on 2 MPI ranks, granq-sim on 2 threads, GROMACS (PME, for the PPPM cases,
  gmx and gmx_d) on 2 cores as 1 or 2 thread-MPI ranks, whichever is faster; interleaved, REPS
  times; their forces at step 0 are compared with a converged Ewald sum (granq EWALD at
  accuracy 1e-10, cross-checked once against LAMMPS ewald 1e-10 and GROMACS double), so that
  they are compared at the same *measured* error: LAMMPS's, at its fastest cutoff for the
  requested accuracy; granq and GROMACS double tuned to at most that (GROMACS mixed runs the
  double settings: its round-off floor on this net-charged system is above the targets).

  --scaling: ms/step of granq-sim alone for N = 1e3 .. 1e6 and each solver, the fitted
  exponent, peak RSS; the table goes into README.md between the scaling-table markers.

Timing. LAMMPS: "Loop time of X on 2 procs for S steps" (setup, kspace tuning and the step-0
force excluded). granq-sim: its printed "S steps in X s" covers the stepping loop but also the
step-0 and final snapshots and the final checkpoint, which are large at big N; so each timed
granq measurement is two runs, S + 1 steps and 1 step, and ms/step = (X_{S+1} - X_1) / S, which
cancels that output (the raw printed figure is kept in the JSON results). GROMACS: md.log's
"Time:" wall time with the counters reset after step 0 (mdrun -resetstep 1), over S steps
(setup and the step-0 force excluded, as for LAMMPS; no trajectory or final configuration).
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
import struct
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

# GROMACS (nm, ps, g/mol, kJ/mol, e): lengths map 1:1 to nm and masses to g/mol, and epsilon-r is
# GROMACS's Coulomb constant f = 1 / (4 pi eps0) in kJ mol^-1 nm e^-2, computed as GROMACS 2022
# does (src/gromacs/math/units.h, CODATA 2018), so that f / epsilon_r = 1: energies in kJ/mol,
# forces in kJ/mol/nm, times in ps and velocities in nm/ps are then granq's reduced values.
GMX_ONE_4PI_EPS0 = 1.0 / (4.0 * math.pi * (8.8541878128e-12 * 1e-9 * 1e3) /
                          (1.602176634e-19 ** 2 * 6.02214076e23))
GMX_MIN_SPACING = 0.3  # finest PME grid spacing the GROMACS search tries (d units = nm)


def fft_friendly(k):
    for p in (2, 3, 5, 7):
        while k % p == 0:
            k //= p
    return k == 1


GMX_GRIDS = [k for k in range(8, 4097) if fft_friendly(k)]  # PME mesh sizes the search tries


def ewald_rtol(rc, real_abs):
    """GROMACS's ewald-rtol = erfc(beta rc) for the beta at which the Kolafa-Perram estimate of
    the real-space RMS force error, 2 q^2 sqrt(n / rc) exp(-beta^2 rc^2), equals real_abs."""
    x2 = math.log(2 * CHARGE * CHARGE * math.sqrt(DENSITY / rc) / real_abs)
    return math.erfc(math.sqrt(max(x2, 1.0)))


def read_trr(path):
    """The frames of a GROMACS .trr file (XDR, big endian, float or double): a list of
    {"step", "box", "x", "v", "f"} (those present) as float64 arrays."""
    with open(path, "rb") as f:
        data = f.read()
    off, frames = 0, []
    while off < len(data):
        magic, _, slen = struct.unpack_from(">3i", data, off)
        if magic != 1993:
            raise Failure("%s: not a trr frame at byte %d" % (path, off))
        off += 12 + (slen + 3) // 4 * 4
        (_, _, box, vir, pres, _, _, xs, vs, fs, natoms, step, _) = \
            struct.unpack_from(">13i", data, off)
        off += 13 * 4
        size = box // 9 if box else (xs or vs or fs) // (3 * natoms)
        dtype = {4: ">f4", 8: ">f8"}[size]
        off += 2 * size  # t, lambda
        frame = {"step": step}
        for name, nbytes in (("box", box), ("vir", vir), ("pres", pres), ("x", xs), ("v", vs),
                             ("f", fs)):
            if nbytes:
                frame[name] = np.frombuffer(data, dtype=dtype, count=nbytes // size,
                                            offset=off).astype(float).reshape(-1, 3)
                off += nbytes
        frames.append(frame)
    return frames


# Debian's GROMACS is built to read timers with rdtscp (GMX_USE_RDTSCP=ON) and mdrun stops when
# the CPUID flags lack it, which some hypervisors hide although the instruction works. This
# preload library (built only then) adds the flag to gmx::CpuInfo::detect()'s result; it finds
# the enum value by name and aborts on an unexpected layout; the rdtscp it runs first would die
# with SIGILL if the instruction really were missing.
RDTSCP_SHIM = r"""
#include <dlfcn.h>
#include <x86intrin.h>
#include <array>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <set>
#include <string>
#include <vector>
namespace gmx {
class CpuInfo {  // the data members of GROMACS 2022's gmx::CpuInfo, in order
public:
    enum class Feature : int;
    static CpuInfo detect();
    static const std::string& featureString(Feature f);
    int supportLevel_, vendor_;
    std::string brandString_;
    int family_, model_, stepping_;
    std::set<Feature> features_;
    std::vector<std::array<int, 4>> logicalProcessors_;
};
CpuInfo CpuInfo::detect() {
    auto real = reinterpret_cast<CpuInfo (*)()>(dlsym(RTLD_NEXT, "_ZN3gmx7CpuInfo6detectEv"));
    if (!real) { std::fprintf(stderr, "rdtscp shim: no gmx::CpuInfo::detect\n"); std::abort(); }
    CpuInfo info = real();
    int rdtscp = -1;
    for (int i = 0; i < 256 && rdtscp < 0; i++) {
        try { if (featureString(static_cast<Feature>(i)) == "rdtscp") rdtscp = i; }
        catch (const std::exception&) {}
    }
    if (rdtscp < 0 || info.supportLevel_ < 2 || info.supportLevel_ > 3 ||
        info.features_.size() > 256) {
        std::fprintf(stderr, "rdtscp shim: unexpected gmx::CpuInfo layout\n");
        std::abort();
    }
    unsigned aux;
    (void)__rdtscp(&aux);
    info.features_.insert(static_cast<Feature>(rdtscp));
    return info;
}
}
"""


class Bench:
    def __init__(self, args):
        self.args = args
        self.granq_sim = os.path.abspath(args.granq_sim)
        self.work = os.path.abspath(args.workdir)
        os.makedirs(self.work, exist_ok=True)
        for name in os.listdir(self.work):  # caches of an earlier run: made afresh
            if re.fullmatch(r"(config_\d+\.npz|reference_\d+\.npy|data_\d+\.lmp|"
                            r"conf_\d+\.gro|topol_\d+\.top)", name):
                os.remove(os.path.join(self.work, name))
        self.time_v = shutil.which("time") and os.path.exists("/usr/bin/time")
        self.configs = {}  # N -> (positions, velocities)
        self.initial_json = {}  # N -> '{"positions": [...], "velocities": [...]}'
        self.references = {}  # N -> reference forces (N x 3)
        self.loads = []  # 1-minute load average at each timed run (the machine is shared)
        self.lmp_env = dict(os.environ, OMP_NUM_THREADS="1")
        self.mpirun = ["mpirun"] + (["--allow-run-as-root"] if os.geteuid() == 0 else []) + \
            ["--bind-to", "none", "-np", str(args.ranks), args.lmp]
        self.gmx_bins = {"mixed": args.gmx, "double": args.gmx_d}
        self.gmx_env = None  # made by gromacs_setup on first use
        self.gmx_shim = False  # whether mdrun runs with the rdtscp preload shim
        self.gmx_errors = {}  # (N, precision, rc, order, rtol, nk) -> (rel, abs, md.log info)
        self.gmx_spacing = {}  # (rc, order) -> (grid spacing, target) found last, to start from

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
                   str(self.args.threads), "--kernels", self.args.granq_kernels, "--quiet"]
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

    # ---------------------------------------------------------------- GROMACS

    def gromacs_setup(self):
        """Environment for gmx: no backups, OpenMP threads from -ntomp only, and the rdtscp shim
        where the CPUID flags lack rdtscp (see RDTSCP_SHIM)."""
        if self.gmx_env is not None:
            return self.gmx_env
        env = dict(os.environ, GMX_MAXBACKUP="-1")
        env.pop("OMP_NUM_THREADS", None)  # mdrun refuses a value differing from -ntomp
        flags = ""
        try:
            with open("/proc/cpuinfo") as f:
                m = re.search(r"^flags\s*:(.*)$", f.read(), re.M)
                flags = m.group(1).split() if m else ""
        except OSError:
            pass
        if flags and "rdtscp" not in flags and platform.machine() in ("x86_64", "AMD64"):
            src = os.path.join(self.work, "gmx_rdtscp_shim.cc")
            lib = os.path.join(self.work, "gmx_rdtscp_shim.so")
            with open(src, "w") as f:
                f.write(RDTSCP_SHIM)
            run([os.environ.get("CXX", "g++"), "-O2", "-shared", "-fPIC", src, "-o", lib, "-ldl"])
            env["LD_PRELOAD"] = lib
            self.gmx_shim = True
            log("  GROMACS: the CPUID flags lack rdtscp, which Debian's mdrun requires; "
                "preloading %s" % lib)
        self.gmx_env = env
        return env

    def gromacs_files(self, n):
        """conf_N.gro (positions and velocities with 10 decimals: GROMACS reads a .gro at the
        precision given by the distance between the decimal points) and topol_N.top: N atoms of
        one type, mass 1, charge q, C6 = C12 = 0, one atom per molecule, no bonds."""
        gro = os.path.join(self.work, "conf_%d.gro" % n)
        top = os.path.join(self.work, "topol_%d.top" % n)
        if not os.path.exists(gro):
            x, v = self.config(n)
            L = box_length(n)
            lines = ["granq side-by-side configuration N=%d seed=%d" % (n, SEED), "%d" % n]
            lines += ["%5d%-5s%5s%5d%15.10f%15.10f%15.10f%15.10f%15.10f%15.10f" %
                      ((i + 1) % 100000, "ION", "Q", (i + 1) % 100000, *x[i], *v[i])
                      for i in range(n)]
            lines.append("%.12f %.12f %.12f" % (L, L, L))
            with open(gro + ".tmp", "w") as f:
                f.write("\n".join(lines) + "\n")
            os.rename(gro + ".tmp", gro)
            with open(top, "w") as f:
                f.write("[ defaults ]\n; nbfunc comb-rule gen-pairs fudgeLJ fudgeQQ\n"
                        "1 1 no 1.0 1.0\n\n[ atomtypes ]\n; name mass charge ptype c6 c12\n"
                        "Q 1.0 0.0 A 0.0 0.0\n\n[ moleculetype ]\nION 0\n\n[ atoms ]\n"
                        "1 Q 1 ION Q 1 %.17g 1.0\n\n[ system ]\ngranq side-by-side N=%d\n\n"
                        "[ molecules ]\nION %d\n" % (CHARGE, n, n))
        return gro, top

    def gromacs_mdp(self, p, steps, forces):
        return "\n".join([
            "; granq side-by-side (tests/benchmarks/side_by_side.py): point charges, NVE",
            "integrator = md", "dt = %.17g" % DT, "nsteps = %d" % steps,
            "continuation = yes", "gen-vel = no", "comm-mode = None", "tcoupl = no",
            "pcoupl = no", "constraints = none",
            "nstxout = 0", "nstvout = 0", "nstfout = %d" % (1 if forces else 0),
            "nstlog = 0", "nstenergy = 0", "nstcalcenergy = 100000",
            "cutoff-scheme = Verlet", "nstlist = %d" % self.args.gmx_nstlist,
            "verlet-buffer-tolerance = 0.005", "pbc = xyz",
            "coulombtype = PME", "rcoulomb = %.17g" % p["rc"],
            "vdwtype = Cut-off", "rvdw = %.17g" % p["rc"], "DispCorr = no",
            "fourier-nx = %d" % p["nk"], "fourier-ny = %d" % p["nk"], "fourier-nz = %d" % p["nk"],
            "pme-order = %d" % p["order"], "ewald-rtol = %.6g" % p["rtol"],
            "ewald-geometry = 3d", "epsilon-surface = 0",
            "epsilon-r = %.17g" % GMX_ONE_4PI_EPS0]) + "\n"

    def gromacs(self, n, precision, p, steps, forces=False, ranks=None):
        """One grompp + mdrun (precision: mixed | double) with PME settings p = {rc, order, rtol,
        nk}, on `ranks` (default gmx_ranks) thread-MPI ranks x threads / ranks OpenMP threads
        (-pin on, CPU only, no PME tuning, no final configuration). steps > 0: ms/step
        from md.log's wall time with the counters reset after step 0 (-resetstep 1, so S steps
        are timed). forces: the step-0 forces from traj.trr. Returns dict(ms, forces, info)."""
        env = self.gromacs_setup()
        binary = self.gmx_bins[precision]
        gro, top = self.gromacs_files(n)
        d = self.tmpdir("gromacs_")
        try:
            with open(os.path.join(d, "grompp.mdp"), "w") as f:
                f.write(self.gromacs_mdp(p, steps, forces))
            # The expected warnings: Ewald with a net charge (neutralised by the uniform
            # background, as in granq and LAMMPS) and, with steps, no centre-of-mass motion
            # removal (as in granq and LAMMPS); any other one is an error.
            _, err = run([binary, "grompp", "-f", "grompp.mdp", "-c", gro, "-p", top, "-o",
                          "topol.tpr", "-po", "mdout.mdp", "-maxwarn", "2"], env=env, cwd=d)
            for w in re.findall(r"^WARNING \d+ \[[^]]*\]:\n((?:  .*\n)+)", err, re.M):
                if not re.search(r"net\s+charge|center\s+of\s+mass\s+motion", w):
                    raise Failure("unexpected grompp warning:\n" + w)
            ranks = ranks or self.args.gmx_ranks
            cmd = [binary, "mdrun", "-s", "topol.tpr", "-g", "md.log", "-o", "traj.trr",
                   "-e", "ener.edr", "-c", "confout.gro", "-noconfout", "-ntmpi", str(ranks),
                   "-ntomp", str(self.args.threads // ranks), "-pin", "on", "-nb", "cpu",
                   "-pme", "cpu", "-notunepme"]
            if steps > 0:
                cmd += ["-resetstep", "1"]
            run(cmd, env=env, cwd=d)
            with open(os.path.join(d, "md.log")) as f:
                text = f.read()
            result = {"info": self.gromacs_info(text)}
            if steps > 0:
                m = re.search(r"^\s*Time:\s+([0-9.]+)\s+([0-9.]+)", text, re.M)
                perf = re.search(r"^Performance:\s+([0-9.]+)", text, re.M)
                if not m or not perf:
                    raise Failure("no Time:/Performance: lines in GROMACS md.log:\n" + text[-2000:])
                wall = float(m.group(2))
                result["ms"] = 1e3 * wall / steps
                # ns/day over the timed steps, as a check that those are the S steps after step 0
                timed = float(perf.group(1)) * wall / 86400 / (DT * 1e-3)
                if abs(timed - steps) > max(1.0, 0.02 * steps):
                    log("    GROMACS: md.log's ns/day implies %.1f timed steps, not %d" %
                        (timed, steps))
            if forces:
                frame = read_trr(os.path.join(d, "traj.trr"))[0]
                assert frame["step"] == 0 and frame["f"].shape == (n, 3)
                result["forces"] = frame["f"]
            return result
        finally:
            shutil.rmtree(d, ignore_errors=True)

    @staticmethod
    def gromacs_info(text):
        info = {}

        def grab(pattern, key, conv=float):
            m = re.search(pattern, text, re.M)
            if m:
                info[key] = conv(m.group(1))

        grab(r"Using a Gaussian width \(1/beta\) of ([0-9.eE+-]+) nm", "inv_beta")
        grab(r"updated every (\d+) steps, buffer ([0-9.]+) nm", "nstlist", int)
        grab(r"updated every \d+ steps, buffer ([0-9.]+) nm", "buffer")
        grab(r"updated every \d+ steps, buffer [0-9.]+ nm, rlist ([0-9.]+) nm", "rlist")
        grab(r"Using (\d+) MPI threads?", "ranks", int)
        grab(r"Using (\d+) OpenMP threads?", "threads", int)
        grab(r"SIMD instructions selected at compile time:\s+(\S+)", "simd", str)
        grab(r"Highest SIMD level supported by all nodes in run:\s+(\S+)", "simd_host", str)
        grab(r"^GROMACS version:\s+(.*)$", "version", str)
        return info

    def gromacs_error(self, n, precision, p, ref):
        key = (n, precision, p["rc"], p["order"], p["rtol"], p["nk"])
        if key not in self.gmx_errors:
            r = self.gromacs(n, precision, p, 0, forces=True)
            self.gmx_errors[key] = rms_error(r["forces"], ref) + (r["info"],)
            log("    GROMACS %s rc=%g order=%d ewald-rtol=%.3g grid=%d^3: measured %.3g" %
                (precision, p["rc"], p["order"], p["rtol"], p["nk"], self.gmx_errors[key][0]))
        return self.gmx_errors[key]

    def gromacs_grid(self, n, rc, order, rtol, target, start, ref):
        """The smallest FFT-friendly PME mesh (GMX_GRIDS, at least 2 pme-order, spacing at least
        GMX_MIN_SPACING) at which GROMACS double's measured error is <= target: from the first
        size >= start, steps of >= 25 % (down while the target holds, else up until it does),
        then bisection (the error falls with the mesh). None if even the finest fails."""
        sizes = [k for k in GMX_GRIDS if 2 * order <= k <= box_length(n) / GMX_MIN_SPACING]
        if not sizes:
            return None
        p = {"rc": rc, "order": order, "rtol": rtol}

        def ok(i):
            return self.gromacs_error(n, "double", dict(p, nk=sizes[i]), ref)[0] <= target

        i = next((j for j, k in enumerate(sizes) if k >= start), len(sizes) - 1)
        if ok(i):
            hi = i  # meets the target; look for a failing lo below
            while True:
                lo = next((j for j in range(hi - 1, -1, -1) if sizes[j] <= 0.8 * sizes[hi]), 0)
                if lo == hi:
                    return sizes[hi]  # the smallest size meets it
                if not ok(lo):
                    break
                hi = lo
        else:
            lo = i  # fails; look for a succeeding hi above
            while True:
                hi = next((j for j in range(lo + 1, len(sizes)) if sizes[j] >= 1.25 * sizes[lo]),
                          len(sizes) - 1)
                if hi == lo:
                    return None  # even the finest fails
                if ok(hi):
                    break
                lo = hi
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if ok(mid):
                hi = mid
            else:
                lo = mid
        return sizes[hi]

    def gromacs_tune(self, n, target, ref):
        """GROMACS PME settings at measured error <= target (relative), fastest in GROMACS
        double. For each pme-order in gmx_orders and rcoulomb in gmx_cutoffs (<= L/2 - 0.5):
        ewald-rtol from the Kolafa-Perram estimate so that the real-space part is half the
        target, then the smallest mesh meeting the target (gromacs_grid, started from the last
        case's spacing for that pair, else the previous cutoff's); then a timing scan of those
        candidates like LAMMPS's cutoff scan. Returns (settings, {candidate: ms}, candidates)."""
        f_rms = float(np.sqrt(np.mean(np.sum(ref ** 2, axis=1))))
        L = box_length(n)
        cutoffs = [rc for rc in self.args.gmx_cutoffs if rc <= L / 2 - 0.5]
        candidates = {}
        for order in self.args.gmx_orders:
            prev = None
            for rc in cutoffs:
                rtol = ewald_rtol(rc, 0.5 * target * f_rms)
                if (rc, order) in self.gmx_spacing:
                    h, t = self.gmx_spacing[(rc, order)]
                    start = L / (h * (target / t) ** (1.0 / order))
                elif prev:
                    start = prev[1] * prev[0] / rc
                else:
                    start = L / 1.0
                nk = self.gromacs_grid(n, rc, order, rtol, target, start, ref)
                if nk is None:
                    log("    GROMACS rc=%g order=%d: target not met at spacing >= %g, skipped" %
                        (rc, order, GMX_MIN_SPACING))
                    continue
                prev = (nk, rc)
                self.gmx_spacing[(rc, order)] = (L / nk, target)
                candidates["rc=%g order=%d" % (rc, order)] = {"rc": rc, "order": order,
                                                              "rtol": rtol, "nk": nk}
        if not candidates:
            raise Failure("GROMACS: no PME setting reached %.3g at N=%d" % (target, n))
        keys = list(candidates)
        best, timings = self.scan(
            keys, lambda k, s: self.gromacs(n, "double", candidates[k], s)["ms"],
            lambda k: "GROMACS double %s grid=%d^3" % (k, candidates[k]["nk"]))
        return candidates[best], timings, candidates

    def gromacs_decomposition(self, n, precision, p):
        """thread-MPI ranks x OpenMP threads (ranks dividing --threads) for settings p: each timed
        as in scan; returns (fastest ranks, {ranks: ms})."""
        choices = [k for k in range(1, self.args.threads + 1) if self.args.threads % k == 0]
        return self.scan(choices, lambda k, s: self.gromacs(n, precision, p, s, ranks=k)["ms"],
                         lambda k: "GROMACS %s %d thread-MPI ranks x %d OpenMP threads" %
                         (precision, k, self.args.threads // k))

    def gromacs_settings(self, p, info, ranks):
        beta = 1.0 / info["inv_beta"] if info.get("inv_beta") else float("nan")
        return ("PME rc=%g beta=%.4g grid=%d^3 order=%d ewald-rtol=%.3g, rlist=%s nstlist=%s, "
                "%d thread-MPI ranks x %d OpenMP threads" %
                (p["rc"], beta, p["nk"], p["order"], p["rtol"], info.get("rlist", "?"),
                 info.get("nstlist", "?"), ranks, self.args.threads // ranks))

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
        result = {"n": n, "lammps": self.lammps_settings("ewald", full["params"]), "rel": rel,
                  "abs": ab, "rel_exact_erfc": rel_exact, "abs_exact_erfc": ab_exact,
                  "ref_rms": float(np.sqrt(np.mean(np.sum(ref ** 2, axis=1))))}
        if self.args.gromacs:
            # GROMACS double PME at a tight setting: checks the units (epsilon-r) and the
            # configuration transfer; mixed precision at the same setting shows its floor.
            p = {"rc": rc, "order": 10, "rtol": 1e-9,
                 "nk": next(k for k in GMX_GRIDS if k >= box_length(n) / 0.35)}
            for precision in ("double", "mixed"):
                r = self.gromacs(n, precision, p, 0, forces=True)
                result["gromacs_" + precision] = rms_error(r["forces"], ref)[0]
            result["gromacs"] = "PME rc=%g grid=%d^3 order=%d ewald-rtol=%.0e" % (
                p["rc"], p["nk"], p["order"], p["rtol"])
        return result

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

    def scan(self, keys, ms_of_steps, describe):
        """ms/step of each setting in keys, the faster of two passes over the list (each run
        about scan_target seconds; the second pass skips settings more than 10 times slower than
        the fastest); ms_of_steps(key, steps) runs one, describe(key) names it in the log.
        Returns (fastest key, {key: ms})."""
        timings, steps = {}, {}
        for key in keys + keys:
            if key in steps and steps[key] is None:
                continue  # failed in the first pass
            if key in timings and timings[key] > 10 * min(timings.values()):
                continue  # clearly not the fastest: no second run
            s = steps.get(key) or self.args.min_steps
            try:
                ms = ms_of_steps(key, s)
                if key not in steps and s * ms < 0.5e3 * self.args.scan_target:
                    s = min(self.args.max_steps, int(1e3 * self.args.scan_target / max(ms, 1e-3)))
                    ms = ms_of_steps(key, s)
            except Failure as e:
                log("    %s: failed, skipped (%s)" % (describe(key), str(e).splitlines()[0]))
                steps[key] = None
                continue
            steps[key] = s
            timings[key] = min(ms, timings.get(key, ms))
            log("    %s: %.3f ms/step (%d steps)" % (describe(key), ms, s))
        if not timings:
            raise Failure("%s: failed at every setting" % describe(keys[0]))
        return min(timings, key=timings.get), timings

    def scan_cutoffs(self, n, style, accuracy):
        """LAMMPS ms/step at each real-space cutoff (see scan); returns (fastest cutoff,
        {rc: ms})."""
        half = box_length(n) / 2
        cutoffs = [rc for rc in self.args.cutoffs if rc <= half - 0.5]
        return self.scan(cutoffs, lambda rc, s: self.lammps(n, style, accuracy, rc, s)["ms"],
                         lambda rc: "LAMMPS %s rc=%g" % (style, rc))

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
        """One group of rows of the table: LAMMPS, granq and, for PPPM, GROMACS mixed and double
        (at the settings tuned in double)."""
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
        # GROMACS PME (only for the PPPM cases): tuned in double to LAMMPS's measured error;
        # mixed precision runs the same settings (its error is measured, not matched).
        gmx = {}
        if style == "pppm" and self.args.gromacs:
            gp, gscan, gcands = self.gromacs_tune(n, l_rel, ref)
            for precision in ("double", "mixed"):
                rel, ab, info = self.gromacs_error(n, precision, gp, ref)
                ranks, decomposition = self.gromacs_decomposition(n, precision, gp)
                gmx[precision] = {"settings": self.gromacs_settings(gp, info, ranks),
                                  "params": gp, "ranks": ranks, "decomposition": decomposition,
                                  "info": info, "requested": None, "rel": rel, "abs": ab,
                                  "ms": []}
                log("    GROMACS %s: %s, measured relative error %.3g" %
                    (precision, gmx[precision]["settings"], rel))
            row["gromacs_scan"] = {k: {"ms": ms, **gcands[k]} for k, ms in gscan.items()}
        # Step count from a short pilot of each, the same for all codes. Each timed(code)(S)
        # returns (ms/step, granq's printed ms/step or None).
        def run_granq(s):
            g = self.granq_timed(n, method, g_acc or 1e-4, s)
            return g["ms"], g["ms_printed"]

        timed = {"lammps": lambda s: (self.lammps(n, style, lammps_accuracy, rc, s)["ms"], None),
                 "granq": run_granq}
        for precision in gmx:
            timed["gromacs_" + precision] = (
                lambda s, p=precision: (self.gromacs(n, p, gmx[p]["params"], s,
                                                     ranks=gmx[p]["ranks"])["ms"], None))
        pilots = {code: self.pilot(lambda s, f=f: f(s)[0]) for code, f in timed.items()}
        steps = self.steps_for(max(pilots.values()))
        log("    timing %d steps x %d repetitions (pilot ms/step: %s)" %
            (steps, self.args.reps, ", ".join("%s %.3g" % kv for kv in pilots.items())))
        codes = list(timed)
        ms = {code: [] for code in codes}
        g_printed = []
        for rep in range(self.args.reps):
            for code in (codes if rep % 2 == 0 else codes[::-1]):
                if code != "granq":
                    self.loads.append(os.getloadavg()[0])  # granq_timed records its own
                value, printed = timed[code](steps)
                ms[code].append(value)
                if printed is not None:
                    g_printed.append(printed)
            log("    rep %d: " % (rep + 1) + ", ".join("%s %.3f" % (c, ms[c][-1]) for c in codes) +
                " ms/step")
        row.update({
            "steps": steps, "scan": scan,
            "lammps": {"settings": self.lammps_settings(style, lmp["params"]),
                       "params": lmp["params"], "requested": lammps_accuracy if style != "cut"
                       else None, "rel": l_rel, "abs": l_abs, "ms": ms["lammps"]},
            "granq": {"settings": self.granq_settings(g_params), "params": g_params,
                      "requested": g_acc, "rel": g_rel, "abs": g_abs, "ms": ms["granq"],
                      "ms_printed": g_printed},
        })
        for precision, entry in gmx.items():
            entry["ms"] = ms["gromacs_" + precision]
            entry["target"] = l_rel
            row["gromacs_" + precision] = entry
        return row


# ---------------------------------------------------------------- side-by-side tables

def fmt_ms(values):
    med, lo, hi = median_range(values)
    return "%.4g (%.4g–%.4g)" % (med, lo, hi)


PEERS = [("lammps", "LAMMPS"), ("gromacs_mixed", "GROMACS mixed"),
         ("gromacs_double", "GROMACS double")]


def missed(entry):
    """A GROMACS entry whose measured error is above its target (LAMMPS's measured error)."""
    return entry.get("target") is not None and entry["rel"] > entry["target"]


def side_by_side_table(rows, cross, meta):
    gmx_rows = [r for r in rows if "gromacs_double" in r]
    out = []
    out.append("## granq vs LAMMPS%s, side by side (%s)" %
               (" and GROMACS" if gmx_rows else "", meta["date"]))
    out.append("")
    out.append("%s; LAMMPS %s on %d MPI ranks, %sgranq-sim (commit %s) --threads %d; generated "
               "by `tests/benchmarks/lammps_side_by_side.sh`; N equal charges q=1, "
               "number density 0.1, d=1, T0=1, seed %d, dt=%g; ms/step: median of %d "
               "(min–max), interleaved. Errors: RMS |F - F_ref| over particles at step 0, "
               "relative to RMS |F_ref| (%s); F_ref = granq EWALD at accuracy 1e-10." %
               (meta["machine"], meta["lammps_version"], meta["ranks"],
                "GROMACS %s (gmx and gmx_d) PME, " % meta["gromacs_version"] if gmx_rows else "",
                meta["commit"], meta["threads"], SEED,
                DT, meta["reps"], "F_ref RMS = %.4f at N=1000" % cross["ref_rms"]
                if cross else "abs. in force units"))
    out.append("")
    if meta.get("load"):
        out.append("1-minute load average at the timed runs: median %.2g (%.2g–%.2g) on %d "
                   "cores; other work on the machine slows all codes, 2-thread and 2-rank "
                   "runs badly, so the ranges are wide." % (*median_range(meta["load"]),
                                                         os.cpu_count() or 0))
        out.append("")
    # Summary: one row per case, each code's measured error and median ms/step.
    peers = [(key, label) for key, label in PEERS if any(key in r for r in rows)]
    out.append("| case | N | granq error | granq ms/step | " +
               " | ".join("%s error | %s ms/step" % (label, label) for _, label in peers) +
               " | " + " | ".join("%s / granq" % label for _, label in peers) + " |")
    out.append("|---|---|---|---|" + "---|---|" * len(peers) + "---|" * len(peers))
    for r in rows:
        gq = r["granq"]
        g_med = statistics.median(gq["ms"])
        cells = ["%s" % r["case"], "%d" % r["n"], "%.3g" % gq["rel"], "%.4g" % g_med]
        ratios = []
        for key, _ in peers:
            e = r.get(key)
            if not e:
                cells += ["–", "–"]
                ratios.append("–")
                continue
            mark = " †" if missed(e) else ""
            cells += ["%.3g%s" % (e["rel"], mark), "%.4g" % statistics.median(e["ms"])]
            ratios.append("**%.2f**%s" % (statistics.median(e["ms"]) / g_med, mark))
        out.append("| " + " | ".join(cells + ratios) + " |")
    out.append("")
    out.append("Ratios: the peer's median ms/step over granq's (above 1: granq is faster). "
               "Each PPPM case's target is LAMMPS's measured error: granq and GROMACS double "
               "are tuned to the loosest setting whose measured error is at most that.")
    if gmx_rows:
        out.append("GROMACS (PME only, for the PPPM cases) is tuned in double precision; "
                   "mixed precision runs the same settings.")
    if any(missed(r[k]) for r in gmx_rows for k in ("gromacs_mixed", "gromacs_double")):
        out.append("† above the target: GROMACS mixed precision has a round-off floor on this "
                   "net-charged system (1e-4 and more, growing with N and the mesh; see also "
                   "the cross-check below): its CPU PME solver skips, but does not zero, the "
                   "k = 0 element of the mesh, so the mesh potential carries a constant of the "
                   "order of the net charge N, whose float round-off the force interpolation "
                   "picks up (on a neutral +-1 configuration mixed and double agree to ~2e-6); "
                   "double precision is unaffected.")
    out.append("")
    # Details: one row per code.
    out.append("| case | N | code | settings | requested accuracy | measured rel. RMS error "
               "| abs. RMS error | steps | ms/step median (min–max) | code / granq ms/step "
               "(medians) | (minima) |")
    out.append("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        gq = r["granq"]
        for key, label in PEERS:
            e = r.get(key)
            if not e:
                continue
            if key == "lammps":
                req = "%.0e (abs.)" % e["requested"] if e["requested"] else "–"
            else:
                req = "≤ %.3g (measured, in double)" % e["target"]
            out.append("| %s | %d | %s | %s | %s | %.3g%s | %.3g | %d | %s | **%.2f** | %.2f |" %
                       (r["case"], r["n"], label, e["settings"], req, e["rel"],
                        " †" if key != "lammps" and missed(e) else "", e["abs"], r["steps"],
                        fmt_ms(e["ms"]), statistics.median(e["ms"]) / statistics.median(gq["ms"]),
                        min(e["ms"]) / min(gq["ms"])))
        req_g = "%.3g (rel. to OCP)" % gq["requested"] if gq["requested"] else "–"
        out.append("| %s | %d | granq | %s | %s | %.3g | %.3g | %d | %s | 1 | 1 |" %
                   (r["case"], r["n"], gq["settings"], req_g, gq["rel"], gq["abs"], r["steps"],
                    fmt_ms(gq["ms"])))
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
    if gmx_rows:
        out.append("GROMACS double candidates (rcoulomb, pme-order; ewald-rtol from the "
                   "Kolafa-Perram estimate so that the real-space error is half the target, "
                   "then the smallest FFT-friendly mesh whose measured error meets the target; "
                   "ms/step as in the LAMMPS scan; the fastest is used):")
        out.append("")
        for r in gmx_rows:
            scan = r["gromacs_scan"]
            best = min(scan, key=lambda k: scan[k]["ms"])
            out.append("- %s N=%d: " % (r["case"], r["n"]) + ", ".join(
                ("**%s grid=%d: %.4g**" if k == best else "%s grid=%d: %.4g") %
                (k, c["nk"], c["ms"]) for k, c in sorted(
                    scan.items(), key=lambda kc: (kc[1]["order"], kc[1]["rc"]))))
        out.append("")
        out.append("GROMACS thread-MPI ranks x OpenMP threads at the chosen settings (ms/step "
                   "as in the scan; the faster is used):")
        out.append("")
        for r in gmx_rows:
            out.append("- %s N=%d: " % (r["case"], r["n"]) + "; ".join(
                "%s " % p + ", ".join(
                    ("**%dx%d: %.4g**" if k == r["gromacs_" + p]["ranks"] else "%dx%d: %.4g") %
                    (k, meta["threads"] // k, ms)
                    for k, ms in sorted(r["gromacs_" + p]["decomposition"].items()))
                for p in ("mixed", "double")))
        out.append("")
        info = gmx_rows[0]["gromacs_double"]["info"]
        out.append("GROMACS runs: one atom type (mass 1, C6 = C12 = 0), no bonds or exclusions, "
                   "the same positions and velocities (a .gro with 10 decimals), nm = d, "
                   "ps = reduced time, epsilon-r = 1/(4 pi eps0) = %.9g kJ mol^-1 nm e^-2 so "
                   "that forces in kJ/mol/nm are reduced forces; integrator md (NVE), "
                   "comm-mode None, Verlet lists with GROMACS's automatic buffer "
                   "(verlet-buffer-tolerance 0.005, nstlist %s; rlist as listed), energies "
                   "only at the last step; `mdrun -nb cpu -pme cpu -notunepme -pin on`. "
                   "Forces: step 0 of `nstfout = 1` with `nsteps = 0`, read from the .trr. "
                   "ms/step: the wall time of md.log's `Time:` line with the counters reset "
                   "after step 0 (`-resetstep 1`), over the S steps after it. Debian's build "
                   "uses %s SIMD kernels (GROMACS suggests %s here)%s." %
                   (GMX_ONE_4PI_EPS0, info.get("nstlist", "?"), info.get("simd", "?"),
                    info.get("simd_host", "?"),
                    "; mdrun ran with a preload shim that reports the rdtscp CPU flag the "
                    "hypervisor hides (Debian's mdrun refuses to start otherwise)"
                    if meta.get("gromacs_shim") else ""))
        out.append("")
    if cross:
        out.append("Reference cross-check, N=%d: granq EWALD 1e-10 vs LAMMPS ewald 1e-10 (%s): "
                   "RMS difference %.3g relative (%.3g absolute) as LAMMPS computes it (pair "
                   "coul/long approximates erfc, error ~1e-7); LAMMPS's k-space forces plus "
                   "the real-space sum with the exact erfc at its g and rc: %.3g relative "
                   "(%.3g absolute)." %
                   (cross["n"], cross["lammps"], cross["rel"], cross["abs"],
                    cross["rel_exact_erfc"], cross["abs_exact_erfc"]))
        if "gromacs" in cross:
            out[-1] += (" GROMACS at %s: %.3g relative in double, %.3g in mixed precision." %
                        (cross["gromacs"], cross["gromacs_double"], cross["gromacs_mixed"]))
        out.append("")
    out.append("granq ms/step = (wall(S+1 steps) - wall(1 step)) / S, which removes the output "
               "granq-sim writes at the start and end (snapshots, checkpoint); LAMMPS: its loop "
               "time. granq also runs hard-sphere collision detection every step, LAMMPS and "
               "GROMACS do not (point charges only).")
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
        cells, memory = {}, {}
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
            memory[n] = "%.0f" % (peak / 1024) if peak else "–"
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
                        "cells": cells, "memory": memory, "exponent": exponent, "rss": rss})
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
    lines += ["", "Peak RSS of granq-sim (MiB, the largest of the timed runs at each N):", "",
              "| solver | " + " | ".join("N=%d" % n for n in sizes) + " |",
              "|---|" + "---|" * len(sizes)]
    for r in results:
        lines.append("| %s | " % r["solver"] +
                     " | ".join(r["memory"].get(n, "–") for n in sizes) + " |")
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


def readme_marker(marker, args):
    """README keeps one table per kernel set: the machine's own (auto) and, from --kernels
    portable, the AVX2 code an AVX-512 machine runs as a CPU without AVX-512 would."""
    return marker + ("-portable" if args.granq_kernels == "portable" else "")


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
    gmx_version = None
    if args.gromacs:
        gmx_version = "?"
        try:
            p = subprocess.run([args.gmx, "-version"], capture_output=True, text=True, timeout=60)
            m = re.search(r"GROMACS version:\s*(.*)", p.stdout + p.stderr)
            gmx_version = m.group(1).strip() if m else "?"
        except (OSError, subprocess.SubprocessError):
            pass
    kind = "?"
    try:
        with open("/proc/cpuinfo") as f:
            flags = f.read()
        kind = "AVX-512" if " avx512f" in flags else ("AVX2" if " avx2" in flags else "SSE2")
    except OSError:
        pass
    if args.granq_kernels == "portable" and kind == "AVX-512":
        kind = "AVX-512, granq on its AVX2 kernels (--kernels portable)"
    return {"machine": "%s (%s), %d cores" % (cpu, kind, os.cpu_count() or 0), "commit": commit,
            "date": datetime.date.today().isoformat(), "lammps_version": version,
            "gromacs_version": gmx_version, "ranks": args.ranks, "threads": args.threads,
            "reps": args.reps}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--granq-sim", required=True)
    ap.add_argument("--lmp", default="lmp")
    ap.add_argument("--workdir", required=True)
    ap.add_argument("--results", required=True, help="markdown file for the table")
    ap.add_argument("--readme", help="README.md whose table to replace (not with --quick)")
    ap.add_argument("--no-readme", dest="readme", action="store_const", const=None,
                    help="leave README.md alone")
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
    ap.add_argument("--granq-kernels", choices=["auto", "portable"], default="auto",
                    help="granq-sim --kernels: portable runs what a CPU without AVX-512 runs")
    ap.add_argument("--gmx", default="gmx", help="GROMACS, mixed precision")
    ap.add_argument("--gmx-d", default="gmx_d", help="GROMACS, double precision")
    ap.add_argument("--no-gromacs", dest="gromacs", action="store_false",
                    help="LAMMPS and granq only")
    ap.add_argument("--gmx-ranks", type=int, default=1,
                    help="thread-MPI ranks of mdrun (OpenMP threads: --threads / this)")
    ap.add_argument("--gmx-nstlist", type=int, default=10)
    ap.add_argument("--only-n", type=lambda v: [int(x) for x in v.split(",")],
                    help="only the cases with these N (comma-separated); README untouched")
    args = ap.parse_args()
    args.min_steps, args.max_steps = 5, 20000
    args.cutoffs = [2.5, 3, 3.5, 4, 5, 6, 7, 8, 9, 10]
    args.scaling_sizes = [1000, 8000, 64000, 216000, 1000000]
    # GROMACS search: rcoulomb x pme-order (4 is GROMACS's default; 5-8 need coarser meshes)
    args.gmx_cutoffs, args.gmx_orders = [4, 5, 6, 8, 10], [4, 5, 6, 8]
    if args.quick:
        args.reps, args.target, args.scan_target = args.reps or 1, 0.5, 0.3
        args.cutoffs = [3, 5]
        args.scaling_sizes = [1000, 8000]
        args.gmx_cutoffs, args.gmx_orders = [4, 6], [4, 6]
    if args.scaling:
        args.gromacs = False
    if args.threads % args.gmx_ranks:
        ap.error("--threads must be a multiple of --gmx-ranks")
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
            write_readme(args.readme, table, readme_marker("scaling-table", args))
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
    if args.only_n:
        cases = [c for c in cases if c[1] in args.only_n]
        if not cases:
            raise Failure("no case with N in %s" % args.only_n)
    cross = bench.cross_check(1000)
    log("cross-check N=1000: granq EWALD 1e-10 vs LAMMPS ewald 1e-10: %.3g relative, with "
        "the exact erfc %.3g" % (cross["rel"], cross["rel_exact_erfc"]))
    rows = [bench.case(*c) for c in cases]
    meta["load"] = bench.loads
    meta["gromacs_shim"] = bench.gmx_shim
    table = side_by_side_table(rows, cross, meta)
    table += "\nTotal runtime of the script: %.0f s.\n" % (time.time() - start)
    print(table)
    with open(args.results, "w") as f:
        f.write(table)
    with open(os.path.splitext(args.results)[0] + ".json", "w") as f:
        json.dump({"meta": meta, "cross_check": cross, "rows": rows}, f, indent=1, default=str)
    log("wrote %s" % args.results)
    if args.readme and not args.quick and not args.only_n:
        # "## title" -> "### title"
        write_readme(args.readme, "#" + table, readme_marker("lammps-table", args))
        log("updated %s" % args.readme)


if __name__ == "__main__":
    try:
        main()
    except Failure as e:
        log("side_by_side.py: %s" % e)
        sys.exit(1)
