"""`pdsph.Simulation` and `pdsph.run` against the command-line program: the same fields bit
for bit, restarts that continue bit for bit, errors raised as `PdsphError`."""

from __future__ import annotations

import math

import numpy as np
import pytest

import pdsph
from conftest import CASES, REPO, assert_bitwise

SOD = CASES / "sod_1d.toml"
BURIED = CASES / "buried_charge_2d.toml"
#: The buried charge in a soil block small enough for a test (a 24 × 30 mm block).
SMALL_BURIED = {"region.0.min": [-0.012, -0.03], "region.0.max": [0.012, 0.0]}


def sets(overrides: dict) -> list:
    out = []
    for s in pdsph.override_strings(overrides):
        out += ["--set", s]
    return out


@pytest.mark.parametrize(
    "case, overrides, steps",
    [
        (SOD, {}, 30),
        (BURIED, SMALL_BURIED, 20),
        (BURIED, {**SMALL_BURIED, "precision": "f32"}, 20),
    ],
    ids=["sod_1d", "buried_charge_2d", "buried_charge_2d_f32"],
)
def test_fields_are_bitwise_the_cli_final_csv(cli, tmp_path, case, overrides, steps):
    csv = tmp_path / "final.csv"
    cli(["run", str(case), "--steps", str(steps), "--out", str(tmp_path / "o"),
         "--final-csv", str(csv), "--threads", "2", *sets(overrides)])
    expected = pdsph.read_final_csv(csv)
    sim = pdsph.Simulation(case, overrides=overrides, threads=1)
    sim.step(steps)
    got = sim.fields()
    assert list(got) == pdsph.FINAL_CSV_HEADER.split(",")
    assert_bitwise(got, expected)
    assert sim.steps == steps and len(sim) == len(got["id"])
    assert np.all(np.diff(got["id"]) > 0), "rows in id order"
    if case == BURIED:
        # both materials present, and the soil is stressed: the soil columns are exercised
        assert set(got["kind"]) == {0, 1}
        assert np.any(got["sxx"] != 0.0) and np.all(got["sxx"][got["kind"] == 0] == 0.0)


def test_run_returns_the_report_and_writes_what_the_cli_writes(cli, tmp_path):
    over = {"time.end": 2.5e-3, "output.interval": 1e-3}
    rep = pdsph.run(SOD, overrides=over, out=tmp_path / "py", threads=2,
                    final_csv=tmp_path / "py.csv")
    cli(["run", str(SOD), "--out", str(tmp_path / "cli"), "--final-csv", str(tmp_path / "cli.csv"),
         *sets(over)])
    assert isinstance(rep, pdsph.RunReport)
    assert rep.steps == 20  # 2.5e-3 / 1.25e-4
    assert (rep.particles, rep.gas_particles, rep.soil_particles) == (1440, 1440, 0)
    assert rep.threads == 2 and not rep.interrupted
    assert rep.first.step == 0 and rep.last.step == 20
    assert rep.last.time == pytest.approx(2.5e-3, rel=1e-12)
    # the gas starts at rest with Σ m e = (1·1 + 1·0.1)/0.4 = 2.75, and keeps its energy
    assert rep.first.kinetic == 0.0 and rep.first.total_energy == pytest.approx(2.75, rel=1e-12)
    assert rep.last.total_energy == pytest.approx(rep.first.total_energy, rel=1e-5)
    assert rep.last.kinetic > 0.0
    t = rep.timings
    parts = [t.linklist, t.preprocess_others, t.initialize, t.sph_link, t.sph_rates,
             t.pd_acceleration, t.solve_others]
    assert t.total == pytest.approx(sum(parts)) and t.total > 0.0
    assert_bitwise(pdsph.read_final_csv(tmp_path / "py.csv"),
                   pdsph.read_final_csv(tmp_path / "cli.csv"))
    for name in ("summary.csv", "series.pvd"):
        assert (tmp_path / "py" / name).read_text() == (tmp_path / "cli" / name).read_text()
    summary = pdsph.read_summary(tmp_path / "py" / "summary.csv")
    assert rep.frames == len(summary["step"]) == len(pdsph.read_pvd(tmp_path / "py" / "series.pvd"))
    assert summary["step"][-1] == rep.last.step
    assert summary["total_energy"][-1] == rep.last.total_energy
    assert summary["kinetic"][-1] == rep.last.kinetic


def test_case_text_and_overrides(tmp_path):
    text = SOD.read_text()
    a = pdsph.Simulation(text, name="sod.toml")
    b = pdsph.Simulation(SOD)
    assert len(a) == len(b) == 1440  # 1280 left + 160 right
    a.step(5)
    b.step(5)
    assert_bitwise(a.fields(), b.fields())
    # the right state at twice the spacing: 80 particles instead of 160
    c = pdsph.Simulation(str(SOD), overrides={"region.1.spacing": 0.0125})
    assert len(c) == 1280 + 80
    d = pdsph.Simulation(SOD, overrides=["region.1.spacing=0.0125"])
    assert len(d) == len(c)
    assert (c.dimension, c.precision, c.end_time, c.dt) == (1, "f64", 0.2, 1.25e-4)


def test_step_and_run_until_follow_the_time():
    sim = pdsph.Simulation(SOD, overrides={"time.end": 1e-3}, threads=1)
    assert (sim.time, sim.steps, sim.threads) == (0.0, 0, 1)
    sim.step()
    sim.step(3)
    assert sim.steps == 4 and sim.time == pytest.approx(4 * 1.25e-4, rel=1e-12)
    sim.run_until(sim.time)  # already there: no step
    assert sim.steps == 4
    sim.run()
    assert sim.steps == 8 and sim.time == pytest.approx(1e-3, rel=1e-12)
    s = sim.summary()
    assert s.step == 8 and s.total_energy == pytest.approx(2.75, rel=1e-5)
    assert s.total_energy == s.kinetic + s.internal + s.stored + s.dissipated
    # pairwise equal and opposite forces: the momentum stays zero to round-off
    assert s.momentum_scale > 0.0 and abs(s.momentum[0]) <= 1e-12 * s.momentum_scale
    assert "step 8" in repr(sim)


@pytest.mark.parametrize("threads", [1, 2])
def test_restart_through_python_continues_bitwise(tmp_path, threads):
    case, over = BURIED, SMALL_BURIED
    straight = pdsph.Simulation(case, overrides=over, threads=2)
    straight.step(8)
    ck = straight.checkpoint(tmp_path / "at8.ckpt")
    straight.step(7)
    resumed = pdsph.Simulation(case, overrides=over, threads=threads, restart=ck)
    assert resumed.steps == 8
    resumed.step(7)
    assert resumed.steps == straight.steps == 15
    assert_bitwise(resumed.fields(), straight.fields())
    assert resumed.summary() == straight.summary()
    again = pdsph.Simulation.restart(case, ck, overrides=over)
    assert again.steps == 8 and again.time == pytest.approx(8 * 5e-8, rel=1e-12)


def test_python_checkpoint_restarts_in_the_cli_and_back(cli, tmp_path):
    sim = pdsph.Simulation(SOD, threads=2)
    sim.step(10)
    ck = sim.checkpoint(tmp_path / "py.ckpt")
    csv = tmp_path / "cli.csv"
    cli(["run", str(SOD), "--restart", str(ck), "--steps", "25", "--out", str(tmp_path / "o"),
         "--checkpoint-every", "5", "--final-csv", str(csv)])
    sim.step(15)
    assert_bitwise(sim.fields(), pdsph.read_final_csv(csv))
    # and the CLI's checkpoint (written at step 25) restarts in Python
    back = pdsph.Simulation(SOD, restart=tmp_path / "o" / "checkpoint.ckpt")
    assert back.steps == 25
    assert_bitwise(back.fields(), sim.fields())


def test_errors_are_pdsph_errors_with_the_message(tmp_path):
    assert issubclass(pdsph.PdsphError, RuntimeError)
    with pytest.raises(pdsph.PdsphError, match=r"region\[1\]\.spacing|region.1.spacing") as e:
        pdsph.Simulation(SOD, overrides={"region.1.spacing": -1.0})
    assert e.value.kind == "invalid" and "sod_1d.toml" in str(e.value)
    with pytest.raises(pdsph.PdsphError, match="cannot read the case file") as e:
        pdsph.Simulation(tmp_path / "missing.toml")
    assert e.value.kind == "case"
    with pytest.raises(pdsph.PdsphError, match="bad.toml"):
        pdsph.Simulation("version = 1\ndimension = [", name="bad.toml")
    with pytest.raises(pdsph.PdsphError, match="expected key=value|not inside a table|index"):
        pdsph.run(SOD, overrides=["region.7.spacing=1"])
    # a checkpoint of another case
    other = pdsph.Simulation(SOD, overrides={"region.1.spacing": 0.0125})
    ck = other.checkpoint(tmp_path / "other.ckpt")
    with pytest.raises(pdsph.PdsphError, match="particles") as e:
        pdsph.Simulation(SOD, restart=ck)
    (tmp_path / "junk.ckpt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(pdsph.PdsphError, match="not a pdsph checkpoint"):
        pdsph.Simulation(SOD, restart=tmp_path / "junk.ckpt")
    # output that cannot be written
    (tmp_path / "a_file").write_text("x")
    with pytest.raises(pdsph.PdsphError) as e:
        pdsph.Simulation(SOD).write_frame(tmp_path / "a_file" / "out")
    assert e.value.kind == "output"
    with pytest.raises(ValueError):
        pdsph.Simulation(SOD, threads=0)
    with pytest.raises(ValueError):
        pdsph.Simulation(SOD).step(-1)
    with pytest.raises(TypeError):
        pdsph.override_strings({"time.end": object()})


def test_an_unstable_run_raises_with_the_diagnostic():
    sim = pdsph.Simulation(CASES / "gas_ball_3d.toml",
                           overrides={"time.dt": 2.3e-7, "time.end": 2e-5})
    with pytest.raises(pdsph.PdsphError, match="CFL violated at step") as e:
        sim.run()
    assert e.value.kind == "unstable"
    assert 0 < sim.steps < 87


def test_override_strings_are_toml():
    assert pdsph.override_strings({
        "time.end": 1e-5, "a.n": 3, "a.flag": False, "a.name": 'rt"ree',
        "region.0.min": (0.0, -0.5), "a.big": 1e300, "a.inf": math.inf,
    }) == ["time.end=1e-05", "a.n=3", "a.flag=false", 'a.name="rt\\"ree"',
           "region.0.min=[0.0, -0.5]", "a.big=1e+300", "a.inf=inf"]
    assert pdsph.override_strings(None) == []
    # a float that needs all 17 digits reads back exactly
    x = 0.1 + 0.2
    sim = pdsph.Simulation(SOD, overrides={"time.end": x})
    assert sim.end_time == x


def test_ctrl_c_stops_a_run_with_a_checkpoint(tmp_path):
    """SIGINT during `pdsph.run` finishes the step, writes the checkpoint and raises
    KeyboardInterrupt; the checkpoint restarts."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "o"
    # the child takes Ctrl-C as an interactive session does, even when this test runs as a
    # background job (whose shell leaves SIGINT ignored, and children inherit that)
    script = (
        "import pdsph, signal, sys\n"
        "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "try:\n"
        f"    pdsph.run({str(CASES / 'sedov_2d.toml')!r}, out={str(out)!r}, threads=1)\n"
        "except KeyboardInterrupt:\n"
        "    sys.exit(42)\n"
        "sys.exit(0)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", script], cwd=REPO)
    deadline = time.time() + 60
    while not (out / "series.pvd").exists() and time.time() < deadline:
        time.sleep(0.05)  # the first frame is written before the first step
    time.sleep(0.3)
    p.send_signal(signal.SIGINT)
    assert p.wait(timeout=120) == 42, "the run did not stop with KeyboardInterrupt"
    ck = out / "checkpoint.ckpt"
    assert ck.exists()
    sim = pdsph.Simulation(CASES / "sedov_2d.toml", restart=ck)
    assert 0 < sim.time < sim.end_time
