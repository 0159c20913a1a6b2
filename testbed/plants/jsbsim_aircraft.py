"""JSBSim aircraft adapter: load an X8 model from the installed ``aircraft/`` folder, start it in
the air near trim from initial conditions in the local NED frame E, step it, and read it back.

Frames and units: E is a local tangent plane at the scenario origin (north, east, down; m). The
flat-earth map between E and geodetic coordinates uses the WGS-84 radii of curvature at the
origin, which is accurate to centimetres over the few kilometres a formation flies. JSBSim's own
quantities are imperial; everything this module returns is SI (m, m/s, rad, rad/s).

JSBSim silently creates an unknown property on write and ignores writes to read-only ones, so
every property this module touches is a constant below and is checked against the model's
property catalog at load time.

Start-up (docs of ``testbed bench``): importing this module loads neither JSBSim nor SciPy
(JSBSim is imported by the first :class:`JSBSimAircraft`, SciPy's optimiser by the first trim),
so ``testbed validate`` can check a model without either (:func:`check_loads`). The copy of a
model folder that carries extra ``<system>`` elements is made once per content (model files and
systems) and shared by every aircraft loaded from it in the process (:func:`_model_copy`).
"""

from __future__ import annotations

import atexit
import hashlib
import io
import json
import math
import os
import re
import shutil
import stat
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING
from xml.etree import ElementTree

import numpy as np
from numpy.typing import NDArray

from testbed.data_files import data_folder
from testbed.geodesy import Origin
from testbed.limits import (
    MAX_AIRCRAFT_BYTES,
    MAX_AIRCRAFT_FILES,
    MAX_TABLE_ROWS,
    InputLimitError,
    file_kind,
    read_regular_file,
    size_text,
)
from testbed.units import FT, KG_PER_SLUG, LBF

if TYPE_CHECKING:
    import jsbsim

Array = NDArray[np.float64]

# Properties written (commands and initial conditions) and read (state). Checked at load.
CMD_AILERON = "fcs/aileron-cmd-norm"
CMD_ELEVATOR = "fcs/elevator-cmd-norm"
CMD_THROTTLE = "fcs/throttle-cmd-norm"
CMD_PITCH_TRIM = "fcs/pitch-trim-cmd-norm"
IC = {
    "lat": "ic/lat-geod-deg",
    "lon": "ic/long-gc-deg",
    "h": "ic/h-sl-ft",
    "terrain": "ic/terrain-elevation-ft",
    "u": "ic/u-fps",
    "v": "ic/v-fps",
    "w": "ic/w-fps",
    "p": "ic/p-rad_sec",
    "q": "ic/q-rad_sec",
    "r": "ic/r-rad_sec",
    "phi": "ic/phi-deg",
    "theta": "ic/theta-deg",
    "psi": "ic/psi-true-deg",
}
READ = {
    "lat": "position/lat-geod-deg",
    "lon": "position/long-gc-deg",
    "h": "position/h-sl-meters",
    "h_agl": "position/h-agl-ft",
    "vn": "velocities/v-north-fps",
    "ve": "velocities/v-east-fps",
    "vd": "velocities/v-down-fps",
    "phi": "attitude/phi-rad",
    "theta": "attitude/theta-rad",
    "psi": "attitude/psi-rad",
    "p": "velocities/p-rad_sec",
    "q": "velocities/q-rad_sec",
    "r": "velocities/r-rad_sec",
    "vt": "velocities/vt-fps",
    "alpha": "aero/alpha-rad",
    "beta": "aero/beta-rad",
    "wow": "gear/wow",
    "thrust": "propulsion/engine/thrust-lbs",
    "throttle_pos": "fcs/throttle-pos-norm",
    "elevator_pos": "fcs/elevator-pos-rad",
    "aileron_pos": "fcs/aileron-pos-rad",
    "udot": "accelerations/udot-ft_sec2",
    "vdot": "accelerations/vdot-ft_sec2",
    "wdot": "accelerations/wdot-ft_sec2",
    "pdot": "accelerations/pdot-rad_sec2",
    "qdot": "accelerations/qdot-rad_sec2",
    "rdot": "accelerations/rdot-rad_sec2",
}
SEEDS = ("simulation/randomseed", "atmosphere/randomseed")
CALM_WIND = ("atmosphere/wind-north-fps", "atmosphere/wind-east-fps", "atmosphere/wind-down-fps")
RUNNING = "propulsion/set-running"
WRITTEN = (CMD_AILERON, CMD_ELEVATOR, CMD_THROTTLE, CMD_PITCH_TRIM, *IC.values(), *SEEDS,
           *CALM_WIND)  # fmt: skip


# Ground contact counts as ``landed`` (not ``crashed``) when it is gentle: a sink rate at contact
# of at most 10 ft/s (3.048 m/s, the largest design landing descent velocity 14 CFR 23.473(d)
# asks of a light aeroplane's landing gear) with the attitude of a controlled belly landing (bank
# within 30 deg, pitch within the +-20 deg of the paper's FBWA limits, Sec. V).
LANDED_SINK_MPS = 10.0 * FT
LANDED_ROLL_RAD = math.radians(30.0)
LANDED_PITCH_RAD = math.radians(20.0)


class AircraftError(ValueError):
    """An aircraft that cannot be loaded: unknown name, broken XML, missing properties."""


class native_output:  # noqa: N801 - used as a context manager, reads like a function
    """Capture what JSBSim's C++ code prints to the process's stdout and stderr (file
    descriptors 1 and 2), so a broken model gives one clean error instead of raw parser output.
    The captured text is in ``.text`` after the block."""

    def __enter__(self) -> native_output:
        sys.stdout.flush()
        sys.stderr.flush()
        self._tmp = tempfile.TemporaryFile(mode="w+b")
        self._saved = [os.dup(1), os.dup(2)]
        os.dup2(self._tmp.fileno(), 1)
        os.dup2(self._tmp.fileno(), 2)
        self.text = ""
        return self

    def __exit__(self, *exc: object) -> None:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(self._saved[0], 1)
        os.dup2(self._saved[1], 2)
        for fd in self._saved:
            os.close(fd)
        self._tmp.seek(0)
        self.text = self._tmp.read().decode("utf-8", "replace").strip()
        self._tmp.close()


def property_catalog(fdm: jsbsim.FGFDMExec) -> dict[str, str]:
    """Every property of a loaded model with its access flags ('R', 'RW')."""
    out = {}
    for line in fdm.query_property_catalog("").splitlines():
        name, _, flags = line.strip().partition(" ")
        out[name] = flags.strip("()")
    return out


def aircraft_root() -> Path:
    """The installed ``aircraft/`` folder (JSBSim aircraft directories plus ``Engines/``)."""
    return data_folder("aircraft")


def available_aircraft(search_dirs: tuple[Path, ...] = ()) -> list[str]:
    """Names of the models in ``search_dirs`` and shipped with the package."""
    names = set()
    for root in (*search_dirs, aircraft_root()):
        if Path(root).is_dir():
            names.update(p.name for p in Path(root).iterdir() if (p / f"{p.name}.xml").is_file())
    return sorted(names)


def find_aircraft(name: str, search_dirs: tuple[Path, ...] = ()) -> Path:
    """The folder holding ``name/name.xml``: the first of ``search_dirs``, then the shipped one."""
    for root in (*search_dirs, aircraft_root()):
        if (Path(root) / name / f"{name}.xml").is_file():
            return Path(root)
    known = ", ".join(available_aircraft(search_dirs))
    raise AircraftError(f"unknown aircraft '{name}' (available: {known})")


_TABLES_CHECKED: dict[tuple[str, int, int], str | None] = {}  # (path, size, mtime) -> problem


def check_aircraft_folder(folder: Path) -> list[tuple[Path, bool]]:
    """The files and folders of an aircraft folder, (path relative to ``folder``, is a folder),
    parents first and ``__pycache__`` left out, after checking that JSBSim can read it in
    bounded time (docs/scenarios.md, "Limits"; :mod:`testbed.limits`).

    Raises AircraftError naming the entry when the folder holds anything but regular files,
    folders and links to regular files (a FIFO, a device, a link to ``/dev/zero``, to a folder or
    to nothing), more than MAX_AIRCRAFT_FILES entries or MAX_AIRCRAFT_BYTES in all (a link
    counts as the file it names), or an XML file with a ``<tableData>`` of more than
    MAX_TABLE_ROWS rows. Nothing is read but the XML files, and those only once sized.
    """
    entries: list[tuple[Path, bool]] = []
    total = 0
    pending = [Path()]
    while pending:
        here = pending.pop()
        try:
            with os.scandir(folder / here) as listing:
                found = sorted(listing, key=lambda e: e.name)
        except OSError as exc:
            raise AircraftError(f"cannot list {folder / here}: {exc.strerror or exc}") from None
        for entry in found:
            rel = here / entry.name
            if entry.name == "__pycache__":
                continue
            if len(entries) >= MAX_AIRCRAFT_FILES:
                raise AircraftError(f"{folder} holds more than {MAX_AIRCRAFT_FILES} files")
            link = entry.is_symlink()
            try:  # a link: what it names (the walk itself never follows one)
                info = os.stat(entry.path) if link else entry.stat(follow_symlinks=False)
            except OSError:
                raise AircraftError(f"{folder}: {rel} is a link to nothing") from None
            is_dir = stat.S_ISDIR(info.st_mode) and not link
            if not is_dir and not stat.S_ISREG(info.st_mode):
                what = ("a link to " if link else "") + file_kind(info.st_mode)
                raise AircraftError(f"{folder}: {rel} is {what}; an aircraft folder may hold "
                                    "only files, folders and links to files")  # fmt: skip
            if is_dir:
                pending.append(rel)
            else:
                total += info.st_size
                if total > MAX_AIRCRAFT_BYTES:
                    raise AircraftError(f"{folder} holds more than {size_text(MAX_AIRCRAFT_BYTES)}"
                                        " of files")  # fmt: skip
            entries.append((rel, is_dir))
    for rel, is_dir in entries:
        if not is_dir and rel.suffix.lower() == ".xml":
            problem = _table_problem(folder / rel)
            if problem:
                raise AircraftError(f"{folder}: {rel}: {problem}")
    return entries


def _table_problem(path: Path) -> str | None:
    """Why the ``<tableData>`` of an XML file are too large for JSBSim, or None (also for XML
    that does not parse: JSBSim then says what is wrong with it)."""
    info = os.stat(path)
    key = (os.path.realpath(path), info.st_size, info.st_mtime_ns)
    if key not in _TABLES_CHECKED:
        problem = None
        try:
            text = read_regular_file(path, MAX_AIRCRAFT_BYTES)
            for _, elem in ElementTree.iterparse(io.BytesIO(text), events=("end",)):
                if elem.tag == "tableData":
                    rows = sum(1 for line in (elem.text or "").splitlines() if line.strip())
                    if rows > MAX_TABLE_ROWS:
                        problem = (f"a <tableData> has {rows} rows, more than the "
                                   f"{MAX_TABLE_ROWS} allowed (JSBSim's load time grows with the "
                                   "square of the rows)")  # fmt: skip
                        break
                    elem.clear()
        except (ElementTree.ParseError, InputLimitError, OSError):
            pass
        _TABLES_CHECKED[key] = problem
    return _TABLES_CHECKED[key]


Files = list[tuple[Path, bytes | None]]
"""An aircraft folder's contents: (path relative to the folder, its bytes; None for a folder)."""


def _with_systems(root: Path, name: str, systems: tuple[str, ...], tmp: Path, files: Files) -> Path:
    """A copy of the aircraft folder ``root/name`` under ``tmp`` whose model XML has
    ``systems`` inserted before its ``<flight_control>`` (or at its end when it has none);
    returns the new aircraft root (``tmp``). ``files``: the folder as :func:`_read_folder`
    read it (a folder's bytes are None)."""
    (tmp / name).mkdir()
    for rel, data in files:
        if data is None:
            (tmp / name / rel).mkdir()
        else:
            (tmp / name / rel).write_bytes(data)
    xml_path = tmp / name / f"{name}.xml"
    # bytes kept as they are whatever the file's declared encoding (systems are ASCII)
    text = xml_path.read_text(encoding="utf-8", errors="surrogateescape")
    found = re.search(r"<flight_control\b", text)
    at = found.start() if found else text.rfind("</fdm_config>")
    if at < 0:  # not a JSBSim model: let JSBSim reject it with its own message
        return root
    xml_path.write_text(text[:at] + "\n".join(systems) + "\n  " + text[at:], encoding="utf-8",
                        errors="surrogateescape")  # fmt: skip
    return tmp


def _read_folder(folder: Path, entries: list[tuple[Path, bool]]) -> Files:
    """The files of an aircraft folder as :func:`check_aircraft_folder` listed it: (path relative
    to ``folder``, its bytes; None for a folder). Links are read as the files they name, each as
    a regular file of bounded size (never a device, whatever the link names by now)."""
    out: Files = []
    for rel, is_dir in entries:
        if is_dir:
            out.append((rel, None))
            continue
        try:
            out.append((rel, read_regular_file(folder / rel, MAX_AIRCRAFT_BYTES)))
        except (InputLimitError, OSError) as exc:
            raise AircraftError(f"{folder}: {rel}: {exc}") from None
    return out


def _digest(*parts: object, files: Sequence[tuple[Path, bytes | None]] = ()) -> str:
    """sha256 of ``parts`` (their ``repr``) and of ``files`` (each path, then its bytes)."""
    h = hashlib.sha256(repr(parts).encode("utf-8", "surrogateescape"))
    for rel, data in files:
        h.update(b"\0d\0" if data is None else b"\0f%d\0" % len(data))
        h.update(rel.as_posix().encode("utf-8", "surrogateescape") + b"\0")
        h.update(data or b"")
    return h.hexdigest()


MAX_MODEL_COPIES = 8
"""Model copies (aircraft folder + systems) kept by a process; the oldest is removed beyond."""

_MODEL_COPIES: dict[str, Path] = {}  # digest of (name, systems, files) -> aircraft root
_COPIES_PID = os.getpid()  # the process whose copies these are (a forked child removes none)


def _model_copy(root: Path, name: str, systems: tuple[str, ...], files: Files) -> Path:
    """The aircraft root to load ``name`` with ``systems`` from: a private temporary copy of
    ``root/name`` with the systems added (:func:`_with_systems`), made once per content and
    shared by every aircraft loaded from it, so a fleet of n aircraft writes one copy, not n.

    ``files`` is the folder as the aircraft's constructor read it (:func:`_read_folder`, every
    time, as :func:`check_aircraft_folder` listed it) and the copy is keyed by the sha256 of
    what was read and of the systems, so an edited model or other
    systems get a copy of their own: an aircraft loads exactly the bytes it would from a fresh
    copy (JSBSim reads every file of a model at load time). The copies live in a folder made by
    :func:`tempfile.mkdtemp` (readable by this user only), at most :data:`MAX_MODEL_COPIES` of
    them, and are removed when the process exits."""
    global _COPIES_PID
    if _COPIES_PID != os.getpid():  # a forked child: its parent's copies are not its own
        _MODEL_COPIES.clear()
        _COPIES_PID = os.getpid()
    key = _digest(name, systems, files=files)
    where = _MODEL_COPIES.get(key)
    if where is not None and (where / name / f"{name}.xml").is_file():
        _MODEL_COPIES[key] = _MODEL_COPIES.pop(key)  # most recently used last
        return where
    while len(_MODEL_COPIES) >= MAX_MODEL_COPIES:
        _remove_copy(next(iter(_MODEL_COPIES)))
    tmp = Path(tempfile.mkdtemp(prefix="testbed-model-"))
    try:
        where = _with_systems(root, name, systems, tmp, files)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if where != tmp:  # not a model: loaded from where it is, no copy kept
        shutil.rmtree(tmp, ignore_errors=True)
        return where
    _MODEL_COPIES[key] = tmp
    return tmp


def _remove_copy(key: str) -> None:
    where = _MODEL_COPIES.pop(key, None)
    if where is not None:
        shutil.rmtree(where, ignore_errors=True)


@atexit.register
def _remove_copies() -> None:
    if _COPIES_PID == os.getpid():
        for key in list(_MODEL_COPIES):
            _remove_copy(key)


KNOWN_GOOD_FILE = "known_good.json"
"""In the shipped ``aircraft/`` folder: the digest of every shipped model that loads in JSBSim
(:func:`load_digest`) and the JSBSim version it was loaded with, written by
``python scripts/known_good_aircraft.py`` and checked current by tests/test_startup.py."""


def check_loads(name: str, search_dirs: tuple[Path, ...] = ()) -> None:
    """Raise AircraftError unless ``JSBSimAircraft(name, search_dirs=search_dirs)`` would load
    (the model exists, its folder passes :func:`check_aircraft_folder`, JSBSim loads it and it
    has every property this module uses), without importing JSBSim for a shipped model known to.

    A shipped model whose files (and the shared ``Engines/``) have the digest
    :data:`KNOWN_GOOD_FILE` records for it, under the JSBSim version installed, is known to
    load: ``testbed validate`` of a shipped scenario reads the files and starts no JSBSim. Any
    other model (the user's, an edited one, another JSBSim) is loaded in JSBSim. Nothing is
    written anywhere."""
    root = find_aircraft(name, tuple(search_dirs)).resolve()
    if root == aircraft_root().resolve():
        digest = load_digest(name)
        known = _known_good()
        if known.get("jsbsim") == _jsbsim_version() and known.get("models", {}).get(name) == digest:
            return
    JSBSimAircraft(name, search_dirs=tuple(search_dirs))


def load_digest(name: str) -> str:
    """sha256 of the shipped model ``name``'s files, the shared ``Engines/`` files and the
    properties this module reads and writes: what :data:`KNOWN_GOOD_FILE` records per model.
    AircraftError for a folder :func:`check_aircraft_folder` refuses."""
    root = aircraft_root()
    try:
        files = _read_folder(root / name, check_aircraft_folder(root / name))
        engines = root / "Engines"
        shared = _read_folder(engines, check_aircraft_folder(engines)) if engines.is_dir() else []
    except AircraftError as exc:
        raise AircraftError(f"aircraft '{name}': {exc}") from None
    key = _digest("loads", name, WRITTEN, tuple(READ.values()), files=files)
    return _digest(key, files=shared)


def _known_good() -> dict:
    """:data:`KNOWN_GOOD_FILE` of the shipped folder ({} when missing or unreadable)."""
    try:
        data = json.loads((aircraft_root() / KNOWN_GOOD_FILE).read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _jsbsim_version() -> str | None:
    """The installed JSBSim's version, without importing it (None when not installed)."""
    return _installed_version("jsbsim")


def _installed_version(name: str) -> str | None:
    """The installed distribution ``name``'s version, without importing it (None when not
    installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return None


def _malfunction_properties(catalog: dict[str, str]) -> dict[str, str]:
    """Failure name -> JSBSim malfunction property of the aircraft's actuators: an elevon
    actuator (its name has 'elevon' and 'left' or 'right') stuck, the throttle one failed to 0."""
    found: dict[str, str] = {}
    for prop in catalog:
        path = prop.lower()
        if "elevon" in path and path.endswith("/malfunction/fail_stuck"):
            for side in ("left", "right"):
                if side in path:
                    found.setdefault(f"elevon_{side}_stuck", prop)
        if "throttle" in path and path.endswith("/malfunction/fail_zero"):
            found.setdefault("motor", prop)
    return found


def _body_to_ned(phi: float, theta: float, psi: float) -> Array:
    """Rotation from the body frame to NED for Euler angles roll, pitch, yaw (rad; ZYX)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([
        [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
        [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
        [-st, sf * ct, cf * ct],
    ])  # fmt: skip


@dataclass(frozen=True)
class Trim:
    """A steady wings-level trim: angles (rad), normalised commands, thrust (N)."""

    airspeed_mps: float
    alpha: float
    beta: float
    phi: float
    elevator: float
    aileron: float
    throttle: float
    thrust_n: float
    residual: float

    @property
    def theta(self) -> float:
        """Pitch attitude of level flight at this alpha, beta and bank (rad)."""
        return level_pitch(self.alpha, self.beta, self.phi)


def level_pitch(alpha: float, beta: float, phi: float) -> float:
    """theta with zero flight-path angle: sin(gamma) = a sin(theta) - b cos(theta) = 0 with
    a = cos(alpha) cos(beta), b = sin(phi) sin(beta) + cos(phi) sin(alpha) cos(beta)."""
    a = math.cos(alpha) * math.cos(beta)
    b = math.sin(phi) * math.sin(beta) + math.cos(phi) * math.sin(alpha) * math.cos(beta)
    return math.atan2(b, a)


@dataclass
class AircraftState:
    """What the adapter reads back, SI units, in E and the body frame."""

    position_m: Array
    velocity_mps: Array
    euler_rad: Array
    rates_rps: Array
    airspeed_mps: float
    alpha_rad: float
    beta_rad: float


STATUS_KEYS = ("lat", "lon", "h", "vt", "phi", "theta", "p", "wow", "h_agl")
"""The READ keys :func:`flight_status` takes, in its order."""


def flight_status(
    values: Sequence[float], contact: Callable[[], tuple[float, float, float]]
) -> str | None:
    """:meth:`JSBSimAircraft.status` of the :data:`STATUS_KEYS` values (raw JSBSim units) read
    at one instant; ``contact()`` gives (sink m/s, roll, pitch rad) at that instant, called only
    on ground contact.

    The per-step trigger of the fleet (height above ground not positive, which NaN also fails,
    or weight on wheels) always gives a status here: a NaN height above ground is ``diverged``
    like a NaN position (:meth:`~testbed.plants.aircraft_fleet.AircraftFleet.advance` relies on
    it when it steps the aircraft one after the other)."""
    lat, lon, h, vt, phi, theta, p, wow, h_agl = values
    if not all(math.isfinite(x) for x in (lat, lon, h, vt, phi, theta, p, h_agl)):
        return "diverged"
    if wow > 0.5 or h_agl <= 0.0:
        sink, roll, pitch = contact()
        gentle = sink <= LANDED_SINK_MPS and abs(roll) <= LANDED_ROLL_RAD
        return "landed" if gentle and abs(pitch) <= LANDED_PITCH_RAD else "crashed"
    if FT * vt < 3.0 or abs(theta) > math.radians(85) or abs(p) > 20.0:
        return "lost_control"
    return None


_CATALOG_CHECKS: dict[tuple, dict[str, str]] = {}
"""Per (name, model files digest, folder loaded, systems): the model passed the property
checks of :class:`JSBSimAircraft` and has these malfunction properties (a model that fails them
is never remembered)."""


class JSBSimAircraft:
    """One JSBSim FDM of a shipped aircraft, stepped at ``dt`` (s)."""

    def __init__(
        self,
        name: str,
        dt: float = 1 / 120,
        seed: int = 0,
        origin: Origin | None = None,
        search_dirs: tuple[Path, ...] = (),
        systems: tuple[str, ...] = (),
    ) -> None:
        """Load ``name`` from ``search_dirs`` or the shipped folder; ``seed`` seeds JSBSim's
        random generators (turbulence) for this aircraft alone. ``systems``: ``<system>``
        elements (XML text) to fly with the model, placed ahead of its ``<flight_control>`` (so
        they run before the airframe's own channels read the commands), e.g. the FBWA of
        :func:`testbed.autopilot.fbwa_jsbsim.fbwa_system_xml`. The model's files are not
        changed: a copy of its folder with the systems added is loaded (one per content, shared
        by the aircraft of a run: :func:`_model_copy`)."""
        root = find_aircraft(name, tuple(search_dirs)).resolve()  # JSBSim resolves relative
        # paths against its own root directory, not the working directory
        try:
            entries = check_aircraft_folder(root / name)
        except AircraftError as exc:
            raise AircraftError(f"aircraft '{name}': {exc}") from None
        self.name = name
        self.dt = dt
        self.origin = origin or Origin()
        self._source = (name, dt, self.origin, tuple(search_dirs), tuple(systems))
        self._root, self._entries = root, entries
        import jsbsim  # here, not at the top: importing this module needs no JSBSim

        jsbsim.FGJSBBase().debug_lvl = 0  # silent start: no banner, no load chatter
        fdm = jsbsim.FGFDMExec(None)
        fdm.set_debug_level(0)
        fdm.set_engine_path(str(aircraft_root() / "Engines"))
        fdm.set_systems_path(str(root / name))
        fdm.set_dt(dt)  # before loading: the models size their servo delay lines from dt
        files = _read_folder(root / name, entries)  # read once: the copy and the trim key
        self._files_digest = _digest(files=files)
        where = root if not systems else _model_copy(root, name, tuple(systems), files)
        with native_output() as chatter:
            fdm.set_aircraft_path(str(where))
            try:
                ok = fdm.load_model(name)
            except Exception as exc:  # JSBSim raises BaseError (and others) on broken XML
                ok, error = False, str(exc)
            else:
                error = ""
        if not ok:
            detail = " ".join((error or chatter.text or "JSBSim rejected the XML").split())
            raise AircraftError(f"aircraft '{name}' failed to load: {detail}")
        self.fdm = fdm
        # the catalog's checks and the malfunction properties, once per model content and
        # process (about 2 ms an aircraft; a batch worker loads the same models every run)
        catalog_key = (name, self._files_digest, str(where), tuple(systems))
        known = _CATALOG_CHECKS.get(catalog_key)
        if known is None:
            catalog = property_catalog(fdm)
            missing = [p for p in (*WRITTEN, *READ.values()) if p not in catalog]
            if missing:
                raise AircraftError(f"aircraft '{name}' lacks properties: {', '.join(missing)}")
            read_only = [p for p in WRITTEN if "W" not in catalog[p]]
            if read_only:
                raise AircraftError(f"aircraft '{name}': properties not writable: {read_only}")
            known = _CATALOG_CHECKS[catalog_key] = _malfunction_properties(catalog)
        pm = fdm.get_property_manager()
        self._read = {k: pm.get_node(v, False) for k, v in READ.items()}
        self._cmd = [pm.get_node(p, False) for p in (CMD_AILERON, CMD_ELEVATOR, CMD_THROTTLE)]
        seed = int(seed) % 2**31  # JSBSim keeps seeds in a C int: larger ones all become -2**31
        fdm[SEEDS[0]] = seed
        fdm[SEEDS[1]] = seed
        self._malfunctions = dict(known)
        self.mass_kg = float(fdm["inertia/mass-slugs"]) * KG_PER_SLUG
        self._engine_started = False

    # -- commands and stepping --------------------------------------------------------------

    def command(self, aileron: float, elevator: float, throttle: float) -> None:
        """Normalised surface commands (-1..1) and throttle (0..1), see aircraft/README.md."""
        self._cmd[0].set_double_value(float(aileron))
        self._cmd[1].set_double_value(float(elevator))
        self._cmd[2].set_double_value(float(throttle))

    def run(self) -> bool:
        """One physics step of dt."""
        return self.fdm.run()

    def system_nodes(self, names: Sequence[str]) -> tuple | None:
        """The property nodes of ``names`` when the model has the first of them (a system it was
        loaded with, such as the FBWA of :mod:`testbed.autopilot.fbwa_jsbsim`), else None."""
        pm = self.fdm.get_property_manager()
        if not names or not pm.hasNode(names[0]):
            return None
        return tuple(pm.get_node(name, False) for name in names)

    def getter(self, key: str) -> Callable[[], float]:
        """The bound reader of a READ property by its short key (raw JSBSim units)."""
        return self._read[key].get_double_value

    def command_setters(self) -> list[Callable[[float], None]]:
        """Bound writers of the aileron, elevator and throttle commands (as :meth:`command`)."""
        return [node.set_double_value for node in self._cmd]

    def set_failure(self, failure: str, on: bool) -> None:
        """Switch a failure on or off through JSBSim's actuator malfunction properties:
        ``elevon_left_stuck`` / ``elevon_right_stuck`` (the elevon actuator holds where it is,
        fail_stuck) or ``motor`` (the throttle actuator fails to zero: no power)."""
        prop = self._malfunctions.get(failure)
        if prop is None:
            raise AircraftError(
                f"aircraft '{self.name}' has no actuator for the failure '{failure}' "
                f"(has: {', '.join(sorted(self._malfunctions)) or 'none'})"
            )
        self.fdm[prop] = 1.0 if on else 0.0

    # -- reading back -----------------------------------------------------------------------

    def value(self, key: str) -> float:
        """A READ property by its short key (raw JSBSim units)."""
        return self._read[key].get_double_value()

    def state(self) -> AircraftState:
        """Position and velocity in E, Euler angles, body rates, airspeed, alpha, beta (SI)."""
        r = self._read
        lat, lon = r["lat"].get_double_value(), r["lon"].get_double_value()
        return AircraftState(
            position_m=self.origin.to_ned(lat, lon, r["h"].get_double_value()),
            velocity_mps=FT * np.array([r[k].get_double_value() for k in ("vn", "ve", "vd")]),
            euler_rad=np.array([r[k].get_double_value() for k in ("phi", "theta", "psi")]),
            rates_rps=np.array([r[k].get_double_value() for k in ("p", "q", "r")]),
            airspeed_mps=FT * r["vt"].get_double_value(),
            alpha_rad=r["alpha"].get_double_value(),
            beta_rad=r["beta"].get_double_value(),
        )

    def acceleration_ned(self) -> Array:
        """The inertial acceleration of the aircraft in E (NED, m/s^2): JSBSim's body-frame
        derivative of the body velocity (udot, vdot, wdot) plus omega x v, rotated to NED. It
        neglects the rotation of NED relative to the Earth (about V / R_earth ~ 3e-6 rad/s)."""
        r = self._read
        phi, theta, psi = (r[k].get_double_value() for k in ("phi", "theta", "psi"))
        C = _body_to_ned(phi, theta, psi)
        v_ned = FT * np.array([r[k].get_double_value() for k in ("vn", "ve", "vd")])
        omega = np.array([r[k].get_double_value() for k in ("p", "q", "r")])
        uvw_dot = FT * np.array([r[k].get_double_value() for k in ("udot", "vdot", "wdot")])
        return C @ (uvw_dot + np.cross(omega, C.T @ v_ned))

    def on_ground_or_nan(self) -> bool:
        """The per-physics-step check (two property reads): True when the height above ground is
        not positive (which a NaN state also fails) or the gear touches. :meth:`status` then says
        which; the attitude and airspeed limits are checked at the publish ticks only."""
        r = self._read
        return not r["h_agl"].get_double_value() > 0.0 or r["wow"].get_double_value() > 0.5

    def status(self) -> str | None:
        """'landed' or 'crashed' on ground contact (:meth:`contact`: landed when the sink rate is
        at most LANDED_SINK_MPS, the bank within LANDED_ROLL_RAD and the pitch within
        LANDED_PITCH_RAD), 'diverged' on NaN/inf, 'lost_control' when the attitude or airspeed
        leaves any flyable range; None while flying."""
        r = self._read
        return flight_status([r[k].get_double_value() for k in STATUS_KEYS], self.contact)

    def contact(self) -> tuple[float, float, float]:
        """(sink rate m/s, positive down; roll rad; pitch rad) now: at ground contact, how the
        aircraft met the ground."""
        r = self._read
        return (FT * r["vd"].get_double_value(), r["phi"].get_double_value(),
                r["theta"].get_double_value())  # fmt: skip

    # -- initial conditions and trim --------------------------------------------------------

    def set_state(
        self,
        position_ned_m: Array,
        airspeed_mps: float,
        heading_rad: float,
        alpha: float = 0.0,
        beta: float = 0.0,
        phi: float = 0.0,
        theta: float | None = None,
        terrain_m: float | None = None,
    ) -> None:
        """Set the initial state (still air assumed for alpha/beta) and run_ic. The terrain is
        at the origin's altitude unless ``terrain_m`` (m above sea level) says otherwise."""
        fdm = self.fdm
        lat, lon, alt = self.origin.to_geodetic(np.asarray(position_ned_m, dtype=float))
        terrain = self.origin.alt_m if terrain_m is None else terrain_m
        fdm[IC["terrain"]] = terrain / FT
        fdm[IC["lat"]], fdm[IC["lon"]], fdm[IC["h"]] = lat, lon, alt / FT
        v = airspeed_mps / FT
        fdm[IC["u"]] = v * math.cos(alpha) * math.cos(beta)
        fdm[IC["v"]] = v * math.sin(beta)
        fdm[IC["w"]] = v * math.sin(alpha) * math.cos(beta)
        for k in ("p", "q", "r"):
            fdm[IC[k]] = 0.0
        fdm[IC["phi"]] = math.degrees(phi)
        fdm[IC["theta"]] = math.degrees(alpha if theta is None else theta)
        fdm[IC["psi"]] = math.degrees(heading_rad)
        fdm.run_ic()
        if not self._engine_started:  # starting the engine again would reset the motor speed
            fdm[RUNNING] = -1
            self._engine_started = True

    def warm_up(self, steps: int) -> None:
        """Hold the aircraft at its initial condition while the motor speed, the servo delay
        lines and filters and the throttle lag settle: ``run_ic(); run()`` repeatedly (run_ic
        resets the rigid-body state but keeps engine and FCS states)."""
        for _ in range(steps):
            self.fdm.run_ic()
            self.fdm.run()
        self.fdm.run_ic()

    def _trim_residual(self, x: Array, airspeed: float, altitude_m: float, settle: int) -> Array:
        """Body accelerations of straight level flight for x = (alpha, beta, phi, elevator,
        aileron, throttle), with the motor and actuators settled at that state (:meth:`warm_up`).
        Angular accelerations are weighted by 10 (rad/s^2 against m/s^2)."""
        alpha, beta, phi, elev, ail, thr = x
        self.fdm[CMD_PITCH_TRIM] = 0.0
        self.command(ail, elev, thr)
        pos = np.array([0.0, 0.0, self.origin.alt_m - altitude_m])
        theta = level_pitch(alpha, beta, phi)
        # the ground is put well below, so a trim may be asked for at any altitude
        self.set_state(pos, airspeed, 0.0, alpha, beta, phi, theta, terrain_m=altitude_m - 500)
        self.warm_up(settle)
        self.fdm.run()  # accelerations are those of the state at the start of this step
        lin = FT * np.array([self.value(k) for k in ("udot", "vdot", "wdot")])
        ang = np.array([self.value(k) for k in ("pdot", "qdot", "rdot")])
        return np.concatenate([lin, 10.0 * ang])

    def trim(self, airspeed_mps: float, altitude_m: float, settle_s: float = 1.25) -> Trim:
        """Steady, straight, wings-level flight at ``airspeed_mps`` (still air) at
        ``altitude_m`` above sea level (ISA).

        Unknowns: alpha, beta, bank, elevator, aileron, throttle (theta from zero flight-path
        angle); residuals: force and moment balance (:meth:`_trim_residual`). JSBSim's own trim
        cannot be used: it marches the motor with a fixed 0.5 s step, which diverges for the
        X8's small propeller inertia (facts 6.4), and it needs a rudder the X8 lacks.
        """
        from scipy.optimize import least_squares

        settle = max(1, round(settle_s / self.dt))  # about 5 throttle-lag time constants
        x0 = np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.5])
        lo = np.array([-0.3, -0.3, -0.5, -1.0, -1.0, 0.0])
        hi = np.array([0.5, 0.3, 0.5, 1.0, 1.0, 1.0])
        sol = least_squares(
            self._trim_residual, x0, bounds=(lo, hi), args=(airspeed_mps, altitude_m, settle),
            x_scale=np.array([0.05, 0.02, 0.02, 0.1, 0.05, 0.1]), xtol=1e-12, ftol=1e-12,
            diff_step=1e-6,
        )  # fmt: skip
        alpha, beta, phi, elev, ail, thr = sol.x
        self._trim_residual(sol.x, airspeed_mps, altitude_m, settle)
        return Trim(
            airspeed_mps, alpha, beta, phi, elev, ail, thr,
            thrust_n=self.value("thrust") * LBF, residual=float(np.max(np.abs(sol.fun))),
        )  # fmt: skip


_TRIMS: dict[tuple, Trim] = {}
"""Trims computed in this process (:func:`cached_trim`), keyed by what a trim depends on."""
MAX_TRIMS = 256


TRIM_TABLE_FILE = "trims.json"
"""In the shipped ``aircraft/`` folder: the trims the shipped scenarios ask for, each under its
:func:`cached_trim` key, as :meth:`JSBSimAircraft.trim` computed them, with the stamp of the
installation that computed them (:func:`trim_search_stamp`; used under the JSBSim version and
search code it names, :data:`TRIM_TABLE_CONDITIONS`); written by ``python
scripts/make_trim_table.py``, checked by tests/test_trim_table.py. A trim search is about 0.8 s
(some 26 000 JSBSim steps), three of them in every paper run."""

_TABLE: dict[tuple, Trim] | None = None  # TRIM_TABLE_FILE as read by this process


TRIM_KEY_FIELDS = (
    "model_digest", "lat_deg", "lon_deg", "origin_alt_m", "airspeed_mps", "altitude_m",
    "settle_s",
)  # fmt: skip
"""The fields of a :func:`cached_trim` key, in order (a :data:`TRIM_TABLE_FILE` entry's
``key``): the model digest, then floats (deg, deg, m, m/s, m above sea level, s)."""


_TRIM_SEARCH_CODE = (
    JSBSimAircraft.trim, JSBSimAircraft._trim_residual, JSBSimAircraft.warm_up,
    JSBSimAircraft.set_state, JSBSimAircraft.command, level_pitch,
)  # fmt: skip
"""The code a trim search runs (its source is in :func:`trim_search_stamp`), as defined here."""

TRIM_TABLE_CONDITIONS = ("jsbsim", "search")
"""The stamp entries a :data:`TRIM_TABLE_FILE` is used under: the JSBSim version and the digest
of the search's code must be this installation's (the model's digest is in each entry's key).
JSBSim computes every residual the search evaluates (a trim is a trim of that FDM's
arithmetic), and the search's code decides what is solved: either one changed, the entries are
no longer this installation's trims."""

TRIM_TABLE_RECORDED = ("scipy", "numpy")
"""Stamp entries recorded as information, not conditions: scipy's least_squares and numpy's
linear algebra choose the path of the iterates, so another version may end the search a few
bits away, but within its convergence, not on another trim. Measured: numpy 1.26.4 with scipy
1.11.4 (pyproject.toml's lower bounds), 2.2.6 with 1.15.3 and 2.4.6 with 1.17.1 all return the
8 shipped trims bit for bit. Refusing the table on such a change would make every run search
again (about 0.8 s a trim) and start a few bits away from every other installation; the table
keeps every installation on the same start. tests/test_trim_table.py compares the entries with
fresh searches bit for bit under the recorded versions, and to :func:`trim_differences`'
tolerances under others, naming the versions that differ."""

TRIM_RESIDUAL_MAX = 1e-6
"""Largest residual (:meth:`JSBSimAircraft._trim_residual`: m/s^2, angular 10 x rad/s^2) of a
trim that counts as converged (the shipped ones: below 1e-11): a start off by this much drifts
0.5 mm in 30 s."""

TRIM_ANGLE_TOL_RAD = 1e-6
"""How far a fresh search's alpha, beta, phi (rad) may be from a table entry's when scipy or
numpy is not the recorded version. Two trims, each with a residual within
:data:`TRIM_RESIDUAL_MAX`, differ by at most ||J^-1||_inf x 2e-6 <= 2.3e-7 (J the residual's
Jacobian in x = (alpha, beta, phi, elevator, aileron, throttle), ||J^-1||_inf <= 0.113 per
m/s^2 at all 8 shipped trims, the bank row the largest); the tolerance leaves 4 x that, yet is
0.00006 deg."""

TRIM_COMMAND_TOL = 1e-6
"""The same for the elevator, aileron (-1..1) and throttle (0..1) commands (the same bound:
x's commands are in the same ||J^-1||_inf)."""

TRIM_THRUST_TOL_N = 1e-4
"""The same for the thrust at trim (N): about 54 N per unit throttle and 2.2 N per rad of alpha
at the shipped trims, so within 6e-5 N for commands and angles within their tolerances. (The
thrust and the residual are reports of the search; a run starts from the angles and the
commands, :func:`start_trimmed`.)"""


def trim_search_stamp() -> dict[str, str | None]:
    """What a trim's bits depend on besides its key: the installed JSBSim, scipy (the
    least-squares search) and numpy, and the sha256 of the search's own code (the methods and
    functions it runs, as source). A :data:`TRIM_TABLE_FILE` holds the stamp it was written
    under; it is used only where the :data:`TRIM_TABLE_CONDITIONS` entries (JSBSim, the search)
    are this installation's, the :data:`TRIM_TABLE_RECORDED` ones (scipy, numpy) are
    information. ``search`` is None when the source cannot be read (then no table matches)."""
    import inspect

    try:
        search: str | None = _digest(*(inspect.getsource(f) for f in _TRIM_SEARCH_CODE))
    except (OSError, TypeError):
        search = None
    return {
        "jsbsim": _jsbsim_version(),
        "search": search,
        "scipy": _installed_version("scipy"),
        "numpy": _installed_version("numpy"),
    }


def read_trim_table(path: Path) -> dict[tuple, Trim]:
    """The entries of a :data:`TRIM_TABLE_FILE` at ``path``, keyed as :func:`cached_trim` keys
    them; empty when the file is missing, unreadable, malformed or written under another JSBSim
    or search code than this installation's (:data:`TRIM_TABLE_CONDITIONS`: its trims would not
    be this installation's). Another scipy or numpy does not matter
    (:data:`TRIM_TABLE_RECORDED`)."""
    try:
        data = json.loads(path.read_text())
        stamp = trim_search_stamp()
        if stamp["search"] is None or any(data[k] != stamp[k] for k in TRIM_TABLE_CONDITIONS):
            return {}
        table = {}
        for entry in data["trims"]:
            k = entry["key"]
            key = (str(k[TRIM_KEY_FIELDS[0]]), *(float(k[f]) for f in TRIM_KEY_FIELDS[1:]))
            table[key] = Trim(**{f: float(entry["trim"][f]) for f in Trim.__dataclass_fields__})
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    return table


def trim_table_library_differences(data: dict) -> dict[str, tuple[object, str | None]]:
    """The :data:`TRIM_TABLE_RECORDED` libraries whose version in ``data`` (a
    :data:`TRIM_TABLE_FILE`'s content) is not the installed one: name -> (recorded, installed);
    {} when the table was computed under the installed scipy and numpy."""
    stamp = trim_search_stamp()
    return {k: (data.get(k), stamp[k]) for k in TRIM_TABLE_RECORDED if data.get(k) != stamp[k]}


def trim_differences(stored: Trim, fresh: Trim) -> list[str]:
    """How ``fresh`` (a search here) differs from ``stored`` (a table entry) beyond the stated
    tolerances (:data:`TRIM_ANGLE_TOL_RAD`, :data:`TRIM_COMMAND_TOL`, :data:`TRIM_THRUST_TOL_N`;
    either residual above :data:`TRIM_RESIDUAL_MAX`; another airspeed), one line per field;
    [] when the two are the same trim. For an installation whose scipy or numpy is not the
    table's (:func:`trim_table_library_differences`): under the recorded ones the two are equal
    bit for bit."""
    problems = []
    tolerances = {"alpha": TRIM_ANGLE_TOL_RAD, "beta": TRIM_ANGLE_TOL_RAD,
                  "phi": TRIM_ANGLE_TOL_RAD, "elevator": TRIM_COMMAND_TOL,
                  "aileron": TRIM_COMMAND_TOL, "throttle": TRIM_COMMAND_TOL,
                  "thrust_n": TRIM_THRUST_TOL_N, "airspeed_mps": 0.0}  # fmt: skip
    for name, tol in tolerances.items():
        a, b = getattr(stored, name), getattr(fresh, name)
        if not abs(b - a) <= tol:
            problems.append(f"{name}: table {a!r}, search {b!r} (|difference| > {tol:g})")
    for which, trim in (("table", stored), ("search", fresh)):
        if not trim.residual <= TRIM_RESIDUAL_MAX:
            problems.append(f"residual: {which} {trim.residual:.3g} > {TRIM_RESIDUAL_MAX:g}")
    return problems


def trim_table() -> dict[tuple, Trim]:
    """The shipped :data:`TRIM_TABLE_FILE`, read once per process."""
    global _TABLE
    if _TABLE is None:
        _TABLE = read_trim_table(aircraft_root() / TRIM_TABLE_FILE)
    return _TABLE


def model_digest(aircraft: JSBSimAircraft) -> str:
    """sha256 of what ``aircraft`` was loaded from: its model folder's files as its constructor
    read them, the shared ``Engines/`` files, its systems and its step ``dt``: two aircraft with
    equal digests load the same bytes, so a trim of one is the trim of the other."""
    name, dt, _, _, systems = aircraft._source
    engines = aircraft_root() / "Engines"
    shared = _read_folder(engines, check_aircraft_folder(engines)) if engines.is_dir() else []
    return _digest("trim", name, dt, systems, aircraft._files_digest, files=shared)


def cached_trim(
    aircraft: JSBSimAircraft, airspeed_mps: float, altitude_m: float, settle_s: float = 1.25
) -> Trim:
    """:meth:`JSBSimAircraft.trim` of ``aircraft``'s model at ``airspeed_mps`` and
    ``altitude_m``, computed on a fresh scratch copy of the model (seed 0: a trim is in calm
    air, no random draw enters it) and remembered for the process, so that an aircraft's start
    never depends on which aircraft or run computed the trim: ``aircraft`` itself is not
    stepped (start it with :func:`start_trimmed`). Keyed by :func:`model_digest`, the origin
    (gravity depends on latitude), the speed, the altitude and ``settle_s``; a batch worker
    trims each (model, speed, altitude) once, not once per run and aircraft. A key the shipped
    :data:`TRIM_TABLE_FILE` holds (:func:`trim_table`) is not searched at all: the table holds
    what this search returned for it, bit for bit, so a run starts the same either way."""
    name, dt, origin, search_dirs, systems = aircraft._source
    key = (
        model_digest(aircraft), origin.lat_deg, origin.lon_deg, origin.alt_m,
        float(airspeed_mps), float(altitude_m), float(settle_s),
    )  # fmt: skip
    trim = _TRIMS.get(key)
    if trim is None:
        trim = trim_table().get(key)
    if trim is None:
        scratch = JSBSimAircraft(name, dt, 0, origin, search_dirs, systems)
        trim = scratch.trim(airspeed_mps, altitude_m, settle_s)
    if key not in _TRIMS:
        while len(_TRIMS) >= MAX_TRIMS:
            _TRIMS.pop(next(iter(_TRIMS)))
        _TRIMS[key] = trim
    return trim


def start_trimmed(
    aircraft: JSBSimAircraft,
    trim: Trim,
    position_ned_m: Array,
    heading_rad: float,
    warm_up_s: float = 1.25,
    terrain_m: float | None = None,
) -> None:
    """Start ``aircraft`` in the air at ``position_ned_m`` flying ``trim`` on ``heading_rad``,
    with its motor and actuators already settled at the trim commands (no start-up transient)."""
    aircraft.fdm[CMD_PITCH_TRIM] = 0.0
    aircraft.command(trim.aileron, trim.elevator, trim.throttle)
    aircraft.set_state(
        position_ned_m, trim.airspeed_mps, heading_rad, trim.alpha, trim.beta, trim.phi,
        trim.theta, terrain_m,
    )  # fmt: skip
    aircraft.warm_up(round(warm_up_s / aircraft.dt))
    # The initial conditions leave a round-off steady wind (~1e-12 ft/s, ground velocity minus
    # the air-relative one); calm air is exactly calm, so a zero wind written later changes nothing.
    for name in CALM_WIND:
        aircraft.fdm[name] = 0.0
