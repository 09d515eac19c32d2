"""``run --vehicle`` takes any installed vehicle plugin, and checks its options against it.

The tests install fake vehicle plugins as a third party would: a module on ``sys.path`` and a
``NAME-VERSION.dist-info`` with an ``alligatr.vehicles`` entry point, found through
``importlib.metadata.distributions`` (monkeypatched, as tests/unit/test_registry.py does).
Each fake records the parameters it is built with and then refuses to be built, so a run stops
there: exit 1, with the plugin's failure, after every option was checked.
"""

from __future__ import annotations

import importlib
import importlib.metadata as md
import re
import sys
import textwrap
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from alligatr.cli import main

ROOT = Path(__file__).resolve().parents[2]
MISSION = "missions/alligatr.yaml"
ALLIGATR = md.distribution("alligatr")

# A live vehicle with a link: it takes --connect (and requires it), --timeout and --preflight.
ROVER = '''
BUILT = []


class Rover:
    description = "a live vehicle for tests, with a link"
    params_schema = {
        "type": "object",
        "additionalProperties": False,
        "required": ["connect"],
        "properties": {
            "connect": {"type": "string", "minLength": 1},
            "heartbeat_timeout": {"x-quantity": "time", "default": "5 s"},
            "preflight": {"enum": ["refuse", "warn"], "default": "refuse"},
            "rate": {"x-quantity": "frequency", "default": "10 Hz"},
        },
    }

    def __init__(self, params):
        BUILT.append(dict(params))
        raise RuntimeError("built, not flown")
'''
# A simulated vehicle (the run steps it: SimulatedVehicle) without a link.
GLIDER = '''
BUILT = []


class Glider:
    description = "a simulated vehicle for tests"
    params_schema = {"type": "object", "properties": {"seed": {"type": "integer"}}}

    def __init__(self, params):
        BUILT.append(dict(params))
        raise RuntimeError("built, not flown")

    def advance(self, dt_s):
        pass

    def truth(self):
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
'''
BROKEN = '''
raise ImportError("no such driver")
'''


Install = Callable[..., str]


@pytest.fixture
def install(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
            request: pytest.FixtureRequest) -> Iterator[Install]:
    """Install vehicle plugins: ``install(rover=ROVER_SOURCE)``; returns the module's name.

    Each call writes one module and one distribution offering the vehicle under the keyword's
    name; the registry then finds alligatr's own distribution and these.
    """
    prefix = "alligatr_t_" + re.sub(r"\W+", "_", request.node.name).strip("_")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(ROOT)
    dists: list[md.Distribution] = []
    found_in = md.distributions
    monkeypatch.setattr(importlib.metadata, "distributions",
                        lambda **kwargs: iter([ALLIGATR, *dists]))

    def add(**vehicles: str) -> str:
        ((name, source),) = vehicles.items()
        module = f"{prefix}_{name}"
        (tmp_path / f"{module}.py").write_text(textwrap.dedent(source), encoding="utf-8")
        importlib.invalidate_caches()
        folder = tmp_path / f"fake_{name}-1.0.dist-info"
        folder.mkdir()
        (folder / "METADATA").write_text(
            f"Metadata-Version: 2.1\nName: fake-{name}\nVersion: 1.0\n", encoding="utf-8")
        cls = name.capitalize()
        (folder / "entry_points.txt").write_text(
            f"[alligatr.vehicles]\n{name} = {module}:{cls}\n", encoding="utf-8")
        dists.extend(d for d in found_in(path=[str(tmp_path)])
                     if d.metadata["Name"] == f"fake-{name}")
        return module

    yield add
    for name in [m for m in sys.modules if m.startswith(prefix)]:
        del sys.modules[name]


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(["run", MISSION, "--quiet", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def built(module: str) -> list[dict[str, object]]:
    """The parameters each construction of the fake vehicle in ``module`` was given."""
    return list(sys.modules[module].BUILT)


# -- the name -------------------------------------------------------------------------------


def test_an_unknown_vehicle_is_a_usage_error_that_lists_the_installed_ones(
        capsys: pytest.CaptureFixture[str], install: Install) -> None:
    install(rover=ROVER)

    code, out, err = run(capsys, "--vehicle", "px4")

    assert (code, out) == (2, "")
    assert err == ("alligatr-fsm run: --vehicle 'px4': no vehicle plugin of that name is "
                   "installed\n  hint: installed: mavlink, mock, rover\n")


@pytest.mark.parametrize(("name", "meant"), [("rovr", "rover"), ("mavlnk", "mavlink"),
                                              ("mok", "mock")])
def test_a_misspelt_vehicle_gets_a_did_you_mean(
        capsys: pytest.CaptureFixture[str], install: Install, name: str, meant: str) -> None:
    install(rover=ROVER)

    code, _, err = run(capsys, "--vehicle", name)

    assert code == 2
    assert err.splitlines() == [
        f"alligatr-fsm run: --vehicle {name!r}: no vehicle plugin of that name is installed",
        f"  hint: did you mean {meant!r}? installed: mavlink, mock, rover"]


def test_without_other_plugins_the_built_in_vehicles_are_listed(
        capsys: pytest.CaptureFixture[str], install: Install) -> None:
    code, _, err = run(capsys, "--vehicle", "px4")

    assert code == 2
    assert err.endswith("  hint: installed: mavlink, mock\n")


# -- a live vehicle plugin with a link -----------------------------------------------------


def test_a_third_vehicle_gets_connect_timeout_and_preflight_as_its_parameters(
        capsys: pytest.CaptureFixture[str], install: Install) -> None:
    module = install(rover=ROVER)

    code, out, err = run(capsys, "--vehicle", "rover", "--connect", "tcp:127.0.0.1:5760",
                         "--timeout", "2", "--preflight", "warn")

    assert (code, out) == (1, "")
    assert err == (f"{MISSION}: vehicle 'rover' from fake-rover could not be built: "
                   "RuntimeError: built, not flown\n")
    assert built(module) == [{"connect": "tcp:127.0.0.1:5760", "heartbeat_timeout": 2.0,
                              "preflight": "warn", "rate": 10.0}]


def test_a_third_vehicle_gets_vehicle_params_after_its_link_s(
        capsys: pytest.CaptureFixture[str], install: Install) -> None:
    module = install(rover=ROVER)

    code, _, err = run(capsys, "--vehicle", "rover", "--connect", "tcp:127.0.0.1:5760",
                       "--timeout", "2", "--vehicle-param", "rate=20 Hz", "--vehicle-param",
                       "heartbeat_timeout=3 s")

    # With --vehicle-param, the vehicle's failure to build is the command line's problem.
    assert code == 2
    assert err.startswith("alligatr-fsm run: --vehicle-param: vehicle 'rover' from fake-rover "
                          "could not be built")
    assert built(module) == [{"connect": "tcp:127.0.0.1:5760", "heartbeat_timeout": 3.0,
                              "preflight": "refuse", "rate": 20.0}]


def test_without_timeout_a_third_vehicle_keeps_its_own_default(
        capsys: pytest.CaptureFixture[str], install: Install) -> None:
    module = install(rover=ROVER)

    code, _, _ = run(capsys, "--vehicle", "rover", "--connect", "tcp:127.0.0.1:5760")

    assert code == 1
    assert built(module) == [{"connect": "tcp:127.0.0.1:5760", "heartbeat_timeout": 5.0,
                              "preflight": "refuse", "rate": 10.0}]


@pytest.mark.parametrize(("args", "message"), [
    ([], "--vehicle rover needs --connect URL (the autopilot's link, such as "
         "tcp:127.0.0.1:5760)"),
    (["--connect", "tcp:127.0.0.1:5760", "--timeout", "0"],
     "--timeout 0.0: expected a number of seconds above 0 and at most 86400 (a day)"),
    (["--connect", "tcp:127.0.0.1:5760", "--timeout", "nan"],
     "--timeout nan: expected a number of seconds above 0 and at most 86400 (a day)"),
    (["--connect", "tcp:127.0.0.1:5760", "--camera", "render"],
     "--camera render flies on the mock vehicle only; with a live vehicle use --camera sim"),
    (["--connect", "tcp:127.0.0.1:5760", "--camera", "capture"],
     "--camera capture needs --source SENSOR=SPEC for at least one sensor"),
], ids=["no connect", "timeout 0", "timeout nan", "render", "capture without sources"])
def test_a_third_live_vehicle_s_options_are_usage_errors_as_for_mavlink(
        capsys: pytest.CaptureFixture[str], install: Install, args: list[str],
        message: str) -> None:
    module = install(rover=ROVER)

    code, out, err = run(capsys, "--vehicle", "rover", *args)

    assert (code, out, err) == (2, "", f"alligatr-fsm run: {message}\n")
    assert built(module) == []


# -- a simulated vehicle plugin without a link ---------------------------------------------


def test_a_simulated_third_vehicle_may_render(
        capsys: pytest.CaptureFixture[str], install: Install) -> None:
    module = install(glider=GLIDER)

    code, _, err = run(capsys, "--vehicle", "glider", "--camera", "render")

    assert code == 1
    assert "could not be built: RuntimeError: built, not flown" in err
    assert built(module) == [{"seed": 0}]  # a simulated vehicle with a seed gets the run's


@pytest.mark.parametrize(("args", "message"), [
    (["--connect", "tcp:127.0.0.1:5760"], "--connect is for --vehicle mavlink"),
    (["--timeout", "1"],
     "--timeout is for --vehicle mavlink (the wait for the autopilot's heartbeat)"),
    (["--camera", "capture", "--source", "primary=0"],
     "--camera capture needs a live vehicle (--vehicle mavlink): real frames come at the "
     "wall clock's pace"),
], ids=["connect", "timeout", "capture"])
def test_a_simulated_third_vehicle_refuses_the_options_of_a_link_as_mock_does(
        capsys: pytest.CaptureFixture[str], install: Install, args: list[str],
        message: str) -> None:
    install(glider=GLIDER)

    code, out, err = run(capsys, "--vehicle", "glider", *args)

    assert (code, out, err) == (2, "", f"alligatr-fsm run: {message}\n")


# -- a vehicle plugin that will not load ---------------------------------------------------


def test_a_vehicle_that_will_not_load_fails_the_run_as_any_plugin_does(
        capsys: pytest.CaptureFixture[str], install: Install) -> None:
    install(wreck=BROKEN)

    code, out, err = run(capsys, "--vehicle", "wreck", "--connect", "tcp:127.0.0.1:5760")

    assert (code, out) == (1, "")
    (line,) = err.splitlines()
    assert line.startswith(f"{MISSION}: vehicle 'wreck' from fake-wreck 1.0 failed to import: "
                           "ImportError: no such driver")
