"""The built-in plane held to ArduPlane SITL's recorded figures (benchmarks/sitl_parity).

The pure core flies the parity script's plane legs (TAKEOFF, a loiter at WP_LOITER_RAD 80, the
tightest turn at 17 and 22 m/s with WP_LOITER_RAD 10, a new 8 m/s wind in flight) with the
parameters SITL flew with, and each row must be within the tool's tolerance of what SITL
measured (sitl_recorded.json). The slow test runs the tool itself: `argus sim` behind a real
bridge, measured only through what the bridge publishes.
"""

from __future__ import annotations

import json
import math
import statistics
import sys

import pytest

from benchmarks.sitl_parity.run import RECORDED, TOLERANCE, sim_params, within
from services.sim.geo import Origin
from services.sim.plane import Plane
from services.sim.vehicle import Config
from tests.support import run

HOME = Origin(-35.363261, 149.165230, 584.0)
DT = 0.02
PHYSICS_ROWS = ("climb_ms", "loiter_radius_m", "turn_radius_17_m", "turn_radius_22_m", "wind_converge_s",
                "wind_speed_ms")


def recorded() -> dict:
    return json.loads(RECORDED.read_text())


def sitl_like() -> dict[str, float]:
    return sim_params(recorded(), "plane")


class CoreFlight:
    """The parity script's plane legs, flown on the pure core; positions in source time."""

    def __init__(self, params: dict[str, float]) -> None:
        self.p = Plane(Config(home=HOME, heading_deg=353, ready_after=2.0, params=params))
        self.track: list[tuple[float, float, float, float, float, float]] = []  # t, n, e, up, wind speed, dir

    def run(self, seconds: float) -> None:
        p = self.p
        for _ in range(round(seconds / DT)):
            p.step(DT)
            speed, direction, _ = p.wind_report()
            self.track.append((p.time, p.state.north, p.state.east, p.state.up, speed, direction))

    def until(self, pred, limit: float, what: str) -> None:
        t0 = self.p.time
        while not pred():
            self.run(0.25)
            assert self.p.time - t0 < limit, f"{what}: not within {limit} s of simulation"

    def near(self, centre: tuple[float, float], dist: float) -> bool:
        return math.hypot(self.p.state.north - centre[0], self.p.state.east - centre[1]) < dist

    def goto(self, centre: tuple[float, float]) -> None:
        lat, lon = HOME.to_latlon(*centre)
        assert self.p.reposition(lat, lon, 100, change_mode=True).ok

    def orbit(self, centre: tuple[float, float], settle: float, measure: float) -> float:
        self.run(settle)
        start = len(self.track)
        self.run(measure)
        return statistics.fmean(math.hypot(n - centre[0], e - centre[1]) for _, n, e, *_ in self.track[start:])

    def fly(self) -> dict[str, float]:
        p, out = self.p, {}
        self.run(3)
        p.params.set("TKOFF_ALT", 80)
        assert p.set_mode(p.mode_number("TAKEOFF")).ok and p.arm().ok
        self.until(lambda: p.state.up > 75, 300, "TAKEOFF to 80 m")
        climb = [(t, up) for t, _, _, up, *_ in self.track if 15 <= up <= 65]
        out["climb_ms"] = statistics.linear_regression([t for t, _ in climb], [u for _, u in climb]).slope
        centre = (900.0, 0.0)
        self.goto(centre)
        self.until(lambda: self.near(centre, 250), 300, "near the loiter point")
        out["loiter_radius_m"] = self.orbit(centre, 40, 90)
        p.params.set("WP_LOITER_RAD", 10)
        for speed in (17, 22):
            assert p.change_speed(0, speed).ok
            centre = (900.0, 600.0 if speed == 17 else 1200.0)
            self.goto(centre)
            self.until(lambda c=centre: self.near(c, 150), 300, f"near the {speed} m/s turn point")
            out[f"turn_radius_{speed}_m"] = self.orbit(centre, 30, 60)
        p.params.set("SIM_WIND_DIR", 270)
        p.params.set("SIM_WIND_SPD", 8)
        t0 = p.time

        def converged() -> bool:
            speed, direction = self.track[-1][4:]
            return abs(speed - 8) < 1.0 and abs((direction - 270 + 180) % 360 - 180) < 20

        self.until(converged, 600, "the wind estimate converges")
        out["wind_converge_s"] = p.time - t0
        start = len(self.track)
        self.run(30)
        out["wind_speed_ms"] = statistics.fmean(w for *_, w, _ in self.track[start:])
        return out


def test_the_plane_core_flies_every_parity_row_within_tolerance_of_sitl():
    rec = recorded()
    figures = CoreFlight(sitl_like()).fly()
    rows = {name: (rec["plane"][name], figures[name]) for name in PHYSICS_ROWS}
    outside = {name: pair for name, pair in rows.items() if not within(name, *pair)}
    assert not outside, f"(SITL, sim) outside {[TOLERANCE[n] for n in outside]}: {outside}"


def test_the_rows_that_were_outside_come_from_modelled_causes_and_the_default_sim_still_differs():
    """Each fixed row fails again when its cause is taken out: the loiter and turns with the
    airframe holding the bank asked for (SIM_BANK_RATIO 1), the wind with an EKF that trusts
    airspeed so much it follows at once; and the default simulator (the switches off) is the
    one session 3 measured outside the tolerance."""
    rec = recorded()
    ideal = CoreFlight({**sitl_like(), "SIM_BANK_RATIO": 1.0}).fly()
    for name in ("loiter_radius_m", "turn_radius_17_m", "turn_radius_22_m"):
        assert not within(name, rec["plane"][name], ideal[name]), (name, ideal[name])
        assert ideal[name] < rec["plane"][name]
    eager = CoreFlight({**sitl_like(), "EK3_WIND_P_NSE": 2.0, "EK3_EAS_M_NSE": 0.5}).fly()
    assert eager["wind_converge_s"] < rec["plane"]["wind_converge_s"] - TOLERANCE["wind_converge_s"][0]
    default = CoreFlight(rec["params"]["plane"]).fly()
    assert default["wind_converge_s"] < 1.0  # the true wind at once
    assert default["loiter_radius_m"] == pytest.approx(80, abs=2)  # exactly WP_LOITER_RAD


def test_the_wind_estimate_is_zero_until_the_plane_flies_then_fuses_air_data():
    flight = CoreFlight(sitl_like())
    p = flight.p
    p.params.set("SIM_WIND_SPD", 6)
    p.params.set("SIM_WIND_DIR", 90)
    flight.run(3)
    assert p.wind_report()[0] == 0.0  # no wind states before the plane flies
    p.params.set("TKOFF_ALT", 60)
    assert p.set_mode(p.mode_number("TAKEOFF")).ok and p.arm().ok
    flight.until(lambda: not p.on_ground, 120, "airborne")
    flight.run(1)
    # alive in flight, set from ground minus air velocity: the wind at once, as EKF3 starts it
    speed, direction, vertical = p.wind_report()
    assert speed == pytest.approx(6, abs=0.3) and direction == pytest.approx(90, abs=5) and vertical == 0.0
    flight.run(120)
    counters = p.wind_estimate.counters
    assert counters["tas_fused"] > 1000 and counters["beta_fused"] > 1000


def test_renamed_parameters_of_a_defaults_file_reach_their_current_names(tmp_path):
    from services.sim.cli import current_names, read_defaults

    parm = tmp_path / "plane.parm"
    parm.write_text("LIM_ROLL_CD 6500\nLIM_PITCH_MAX 2500\nLIM_PITCH_MIN -2000\nWP_LOITER_RAD 80\n"
                    "ARSPD_FBW_MIN 12\nAIRSPEED_MIN 10\n")
    assert current_names(read_defaults(str(parm))) == {
        "ROLL_LIMIT_DEG": 65.0, "PTCH_LIM_MAX_DEG": 25.0, "PTCH_LIM_MIN_DEG": -20.0, "WP_LOITER_RAD": 80.0,
        "AIRSPEED_MIN": 10.0,  # the current name, given in the same file, wins over the old one
    }


@pytest.mark.slow
def test_the_parity_tool_against_the_recorded_figures(mesh, tmp_path):
    """`python -m benchmarks.sitl_parity.run --recorded`: argus sim behind a real bridge. At
    speedup 20 (the tool's own advice for --recorded; half the suite time of 10) the arming
    timeline rows carry the bridge's wall-clock arming retry (1 s of wall time is 20 s of
    simulation), so only the flight rows and the stream rates are held here; the timeline is held at
    the tool's default speedup 5 (services/sim/README.md)."""
    out = tmp_path / "figures.json"
    proc = run([sys.executable, "-m", "benchmarks.sitl_parity.run", "--recorded", "--model", "plane",
                "--speedup", "20", "--json", str(out)], env=mesh, timeout=900)
    assert out.exists(), proc.stdout[-3000:] + proc.stderr[-3000:]
    figures = json.loads(out.read_text())["plane"]
    assert "| loiter_radius_m | 96.76 |" in proc.stdout
    for name in (*PHYSICS_ROWS, "rate_position_hz", "rate_attitude_hz", "rate_wind_hz", "rate_gps_hz"):
        assert within(name, figures["sitl"][name], figures["sim"][name]), (name, figures["sim"][name])
