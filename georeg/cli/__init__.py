"""The ``georeg`` command line: thin click commands over the library API (rasterio's ``rio``
is the model). Every user error is a one-line message on stderr and exit status 2; an
unexpected failure is a one-line "internal error" with exit status 1 (set ``GEOREG_DEBUG=1``
for the traceback); Ctrl-C is one line and exit status 130. Commands are imported when run
(:class:`LazyGroup`), so ``georeg --help`` starts at once."""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import click

from .._checks import MIN_WORKERS
from ..errors import GeoregError, InputError

__all__ = [
    "main",
    "cli",
    "fail",
    "handle_errors",
    "check_outputs_against_inputs",
    "crs_option",
    "parse_pose",
    "ortho_option",
    "dem_option",
    "camera_option",
    "dem_nodata_option",
    "out_file_option",
    "OutFile",
    "writable_file",
    "writable_dir",
]

EXIT_USAGE = 2
EXIT_INTERNAL = 1
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a process ended by Ctrl-C


def fail(message: str, code: int = EXIT_USAGE) -> None:
    """Print ``georeg: error: message`` on stderr and exit with ``code``."""
    click.echo(f"georeg: error: {message}", err=True)
    raise SystemExit(code)


def crs_option(value: str | None, option: str) -> Any:
    """Parse a CRS given on the command line (``None`` passes through); errors name the
    option. The CRS must have a horizontal part (projected or geographic): positions are
    given or written in it."""
    if value is None:
        return None
    from ..geo.crs import geocentric_hint, horizontal_crs, parse_crs

    text = _crs_file_text(value, option)
    try:
        crs = parse_crs(value if text is None else text)
    except GeoregError as e:
        raise InputError(f"{option}: {str(e).removeprefix('crs: ')}") from None
    h = horizontal_crs(crs)
    if not (h.is_projected or h.is_geographic):
        raise InputError(
            f"{option}: {crs.name!r} ({value}) has no horizontal coordinates; give a projected "
            f"or geographic CRS (e.g. EPSG:32734 or EPSG:4326){geocentric_hint(crs)}"
        )
    return crs


def _crs_file_text(value: str, option: str) -> str | None:
    """The CRS text in the file ``value`` names (a ``.prj`` or ``.wkt`` beside the data, as
    GDAL's ``-t_srs`` and Orthority's ``--crs`` take one), None when ``value`` names no file:
    the user passing the EO table's ``.prj`` was told its path is not a CRS."""
    import os

    if "\n" in value or len(value) > 4096 or not os.path.isfile(value):
        return None
    try:
        with open(value, encoding="utf-8-sig") as fh:
            return fh.read(1 << 20).strip()
    except (OSError, UnicodeDecodeError) as e:
        why = e.strerror if isinstance(e, OSError) else "not a text file: give WKT, PROJ or EPSG"
        raise InputError(f"{option} {value}: cannot read the CRS file ({why})") from None


def parse_pose(text: str, option: str = "--pose") -> Any:
    """``"x,y,z,heading,pitch,roll"`` (metres, degrees) -> :class:`georeg.Pose`; errors name
    ``option``."""
    import math

    from ..camera import Pose

    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 6:
        raise InputError(f"{option} needs 6 comma-separated numbers x,y,z,h,p,r, got {text!r}")
    try:
        v = [float(x) for x in parts]
    except ValueError:
        raise InputError(f"{option}: not numbers: {text!r}") from None
    if not all(math.isfinite(x) for x in v):
        raise InputError(f"{option}: not finite numbers: {text!r}")
    _warn_if_radians(v[3:], option)
    return Pose.from_heading_pitch_roll(v[:3], *v[3:])


#: Largest tilt (pitch or roll, degrees) of the radians reading of a pose's angles for which
#: they may be radians: beyond it the camera would look at the horizon, so they are degrees.
_RADIANS_MAX_TILT_DEG = 80.0


def _warn_if_radians(hpr: list[float], option: str) -> None:
    """Warn when a pose's heading, pitch and roll may be radians: all within +-2 pi, read
    as radians more than a degree from the degrees reading, and an aerial attitude (tilts
    below :data:`_RADIANS_MAX_TILT_DEG`). ``ortho`` and ``synth`` have no reference to
    match, so nothing tells the two readings apart (a nadir photo flown near grid north has
    angles that small in degrees too): a warning, never an error; it had been silent, and
    the orthophoto or the rendered photo silently wrong."""
    import math
    import warnings

    rad = [math.degrees(a) for a in hpr]
    if not all(abs(a) <= 2.0 * math.pi for a in hpr):
        return
    if max(abs(r - a) for r, a in zip(rad, hpr, strict=True)) <= 1.0:
        return
    if max(abs(rad[1]), abs(rad[2])) >= _RADIANS_MAX_TILT_DEG:
        return
    given = ", ".join(f"{a:g}" for a in hpr)
    meant = ", ".join(f"{a:.1f}" for a in rad)
    warnings.warn(
        f"{option}: heading, pitch, roll {given} are read as degrees; they are all within "
        f"+-2 pi: if they are radians, give them in degrees ({meant})",
        UserWarning,
        stacklevel=3,
    )


def _file_option(
    name: str, dest: str | None, help: str, required: bool = True, dir_okay: bool = False
) -> Any:
    decls = (name,) if dest is None else (name, dest)
    return click.option(
        *decls,
        required=required,
        type=click.Path(dir_okay=dir_okay, path_type=Path),
        metavar="FILE",
        help=help,
    )


# Options shared by several commands (one declaration each, as rasterio's ``rio`` does).
def ortho_option(
    help: str = (
        "Reference orthophoto: GeoTIFF/COG, VRT, JPEG 2000, ERDAS .img, GeoPackage, JPEG/PNG "
        "with a world file and .prj, or any raster GDAL reads georeferenced (any CRS); or "
        "tiles of one grid: a folder, a quoted glob pattern or a ZIP of them."
    ),
) -> Any:
    # A folder or a pattern of tiles is mosaicked by the raster reader (geo/mosaic.py).
    return _file_option("--ortho", None, help, dir_okay=True)


def dem_option(
    help: str = (
        "DEM: GeoTIFF/COG, VRT, ESRI ASCII grid (.asc), .bil/.flt, XYZ, netCDF, DTED or any "
        "raster GDAL reads georeferenced. "
        "Heights in metres, or in the unit the file states (band unit tag: ft, US survey ft, "
        "cm, ...; or the vertical CRS of a compound CRS such as EPSG:6360). Tiles as for "
        "--ortho (SRTM's: 'srtm/*.hgt')."
    ),
) -> Any:
    return _file_option("--dem", None, help, dir_okay=True)


def camera_option(
    help: str = (
        "Camera file, format detected by content: georeg camera JSON, Orthority interior "
        "parameters (YAML/JSON), OpenSfM/ODM cameras.json or reconstruction.json, COLMAP "
        "cameras.txt, an OpenCV calibration (FileStorage YAML/XML/JSON) or a Metashape "
        "calibration XML (docs/formats.md)."
    ),
    required: bool = True,
) -> Any:
    return _file_option("--camera", "camera_path", help, required=required)


def dem_nodata_option() -> Any:
    return click.option(
        "--dem-nodata",
        type=float,
        default=None,
        help="Extra DEM nodata value (e.g. 0 for an SRTM border fill without a nodata tag).",
    )


def max_size_option(default: float, help: str) -> Any:
    """``--max-size GB``: the largest output or render a command starts (refused before work)."""
    return click.option(
        "--max-size",
        "max_size_gb",
        type=click.FloatRange(0, min_open=True),
        default=default,
        show_default=True,
        help=help,
    )


#: ``scheme:/rest`` of a URL once :class:`pathlib.Path` has folded its ``//`` (``https://x``
#: becomes ``https:/x``); a scheme of two letters or more (``C:/`` is a Windows drive).
_URL = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]+):/+(.*)$")


def as_url(value: Any) -> str | None:
    """The URL a path option was given (``https://host/photo.jpg``, ``s3://bucket/dem.tif``),
    restored as typed, or None for a local path (one that exists is local whatever its
    name)."""
    text = os.fspath(value) if isinstance(value, str | os.PathLike) else None
    if not isinstance(text, str) or os.path.exists(text):
        return None
    m = _URL.match(text)
    return None if m is None else f"{m.group(1)}://{m.group(2)}"


def _url_error(name: str, url: str) -> str:
    return f"{name} {url}: a URL; georeg reads and writes local files: download it first"


def _check_output(ctx: click.Context, param: click.Parameter, value: Any, directory: bool) -> Any:
    if value is None or ctx.resilient_parsing:
        return value
    from .._atomic import check_creatable

    url = as_url(value)
    if url is not None:
        fail(_url_error(param.opts[0], url).replace("download it first", "give a local path"))
    try:
        check_creatable(value, directory=directory)
    except InputError as e:
        fail(f"{param.opts[0]} {e}")
    return value


def writable_file(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
    """Click callback of an output file option (``--out FILE``, ``--truth``, ...): before the
    command runs, its directory must exist and take a new file
    (:func:`georeg._atomic.check_creatable`), so that a long run never ends in "cannot
    write"; else one line naming the option, the path and the reason, exit status 2."""
    return _check_output(ctx, param, value, directory=False)


def writable_dir(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
    """Click callback of an output folder option (``--out DIR``, ``--report``, ...): the folder
    must be writable, or creatable where its nearest existing ancestor is; as
    :func:`writable_file`."""
    return _check_output(ctx, param, value, directory=True)


class OutFile(click.Path):
    """An output file's path: a file, never a folder. A name ending in ``/`` means a folder
    (``--out results/``) and is refused before ``pathlib`` drops the slash and the result is
    written as a file named ``results``. With ``json`` (what the file holds, e.g.
    "RESULT.json"), :func:`check_outputs_against_inputs` refuses a name with another
    extension (``--out pose.csv``): the JSON would be written under a name that says
    otherwise."""

    name = "file"

    def __init__(self, json: str | None = None) -> None:
        super().__init__(dir_okay=False, path_type=Path)
        self.json = json

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, str) and value.endswith(("/", os.sep)):
            self.fail(
                f"{value!r} ends with {value[-1]!r}, a folder: give the path of the file in it",
                param,
                ctx,
            )
        return super().convert(value, param, ctx)


def _json_named_otherwise(name: str, out: Any, param: click.Parameter) -> str | None:
    """The error for a JSON output (an :class:`OutFile` with ``json``) whose name has another
    extension, else None."""
    what = getattr(param.type, "json", None)
    suffix = Path(os.fspath(out)).suffix
    if what is None or not suffix or suffix.lower() == ".json":
        return None
    return (
        f"{name} {out}: {what} is JSON, not the {suffix} its name says; give a name ending in "
        ".json (georeg flight writes a folder's poses as EO CSV, Orthority, COLMAP, ODM "
        "gcp_list and GeoJSON)"
    )


def out_file_option(dest: str, help: str) -> Any:
    """``--out FILE``, required: the command's output file, checked writable first."""
    return click.option(
        "--out",
        dest,
        required=True,
        type=OutFile(),
        callback=writable_file,
        help=help,
    )


def dask_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """``--workers N`` (a local Dask cluster) and ``--scheduler ADDRESS`` (an existing one)."""
    fn = click.option(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="Address of an existing dask.distributed scheduler (e.g. tcp://host:8786).",
    )(fn)
    return click.option(
        "--workers",
        type=click.IntRange(MIN_WORKERS),
        default=1,
        show_default=True,
        help="Worker processes of a local Dask cluster (1: in this process, no Dask needed).",
    )(fn)


def _for_the_user(category: type[Warning], filename: str) -> bool:
    """Whether a warning is georeg's word to the user: one of georeg's own categories (the
    camera checks' FieldOfViewWarning, DistortionWarning, PrincipalPointWarning, ...) or a
    UserWarning issued from georeg's code; not a library's deprecation or runtime warning."""
    if category.__module__.split(".")[0] == "georeg":
        return True
    package = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    here = os.path.abspath(filename).startswith(package + os.sep)
    return issubclass(category, UserWarning) and here


def show_warning(message: Warning | str) -> None:
    """One of georeg's warnings to the user (:func:`_for_the_user`) as the commands show it:
    one line on stderr, ``WARNING: message``, as solve's result warnings read, without
    Python's source path and code line."""
    click.echo(f"WARNING: {' '.join(str(message).split())}", err=True)


def _param_name(param: click.Parameter) -> str:
    """How the user knows a parameter: its option (``--out``), or its argument (``PHOTO``)."""
    return param.opts[0] if isinstance(param, click.Option) else param.human_readable_name


def _real(path: Any) -> str:
    return os.path.normcase(os.path.realpath(os.fspath(path)))


#: The image inputs, and what each is: the photo is never the ortho's or the DEM's file.
_IMAGE_INPUTS = {
    "PHOTO": "the aerial photo",
    "--ortho": "the reference orthophoto",
    "--dem": "the elevation model",
}


def check_outputs_against_inputs(ctx: click.Context) -> None:
    """Refuse, before the command runs, an output file that is one of its input files
    (``--out camera.json``: the result would replace the camera file) or the same file as
    another output (``--out r.json --truth r.json``: the one written last would win), and a
    JSON output named as another format (``--out pose.csv``).

    Outputs are the parameters checked by :func:`writable_file` and :func:`writable_dir`;
    inputs are the other path parameters but folders, and a path-like argument that names an
    existing file (``georeg flight`` takes a photo or a manifest CSV as PHOTOS). Paths are
    compared resolved (``./a``, ``a``, a symbolic link to it are one file). PHOTO must be
    another file than --ortho and --dem.

    Raises
    ------
    InputError
        ``"--out PATH: is the --camera file (an input): writing there would overwrite it;
        give --out another path"``, ``"--truth PATH: the same path as --out; ..."``, or
        ``"--ortho PATH: the same file as PHOTO; ..."``.
    """
    outputs: list[tuple[str, Any, bool]] = []
    params_out: list[click.Parameter] = []  # the parameter of each output
    inputs: list[tuple[str, Any]] = []
    for param in ctx.command.params:
        value = ctx.params.get(param.name or "")
        if value is None or isinstance(value, bool) or not isinstance(value, str | os.PathLike):
            continue
        named = isinstance(param.type, click.Path) or isinstance(param, click.Argument)
        url = as_url(value) if named else None
        if url is not None:  # it said "photo not found" of https:/host/photo.jpg
            raise InputError(_url_error(_param_name(param), url))
        if param.callback in (writable_file, writable_dir):
            outputs.append((_param_name(param), value, param.callback is writable_dir))
            params_out.append(param)
        elif os.path.isfile(os.fspath(value)) or (
            isinstance(param.type, click.Path) and not os.path.isdir(os.fspath(value))
        ):
            # An input folder is not written over: an output folder may be it (results
            # beside the photos), an output file there is refused as a folder already.
            inputs.append((_param_name(param), value))
    images = [(n, v) for n, v in inputs if n in _IMAGE_INPUTS]
    for i, (name, path) in enumerate(images):
        for other, first in images[:i]:
            # The ortho given as the DEM too is named by its content ("looks like an
            # orthophoto ...; --ortho and --dem swapped?"), which says more.
            if "PHOTO" in (name, other) and _real(path) == _real(first):
                raise InputError(
                    f"{name} {path}: the same file as {other}; they are two files ({other}: "
                    f"{_IMAGE_INPUTS[other]}, {name}: {_IMAGE_INPUTS[name]})"
                )
    for i, (name, out, is_dir) in enumerate(outputs):
        for other, path in inputs:
            if _real(out) == _real(path):
                what = "folder" if is_dir else "file"
                raise InputError(
                    f"{name} {out}: is the {other} {what} (an input): writing there would "
                    f"overwrite it; give {name} another path"
                )
        for other, path, other_is_dir in outputs[:i]:
            # Two output folders may be one (flight --ortho-dir OUT: its files have names
            # of their own); a file is never another output.
            if not (is_dir and other_is_dir) and _real(out) == _real(path):
                raise InputError(
                    f"{name} {out}: the same path as {other}; give each output its own path"
                )
    for (name, out, _), param in zip(outputs, params_out, strict=True):
        why = _json_named_otherwise(name, out, param)
        if why is not None:
            raise InputError(why)


def handle_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn georeg's own errors (bad input, no consensus) into one-line messages, and its
    warnings into one-line ``WARNING:`` lines (:func:`show_warning`; other warnings are
    shown as before). Before the command runs, its outputs are checked against its inputs
    (:func:`check_outputs_against_inputs`).

    Anything else is a bug, not bad input (the readers validate what they read): it is still
    reported on one line, as an internal error naming the exception type, exit status 1.
    """
    import functools
    import warnings

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with warnings.catch_warnings():
            previous = warnings.showwarning

            def show(
                message: Warning | str,
                category: type[Warning],
                filename: str,
                lineno: int,
                file: Any = None,
                line: str | None = None,
            ) -> None:
                if _for_the_user(category, filename):
                    show_warning(message)
                else:
                    previous(message, category, filename, lineno, file, line)

            warnings.showwarning = show
            ctx = click.get_current_context(silent=True)
            if ctx is not None:
                try:
                    check_outputs_against_inputs(ctx)
                except InputError as e:
                    fail(str(e))
            return _run_reporting_errors(fn, args, kwargs)

    return wrapper


def _run_reporting_errors(fn: Callable[..., Any], args: Any, kwargs: Any) -> Any:
    """``fn(*args, **kwargs)`` with errors reported as :func:`handle_errors` says."""
    try:
        return fn(*args, **kwargs)
    except (click.ClickException, click.exceptions.Exit, click.exceptions.Abort):
        raise  # click's own: usage errors are reported by main()
    except GeoregError as e:
        fail(str(e))
    except OSError as e:
        if e.filename is None and e.__cause__ is not None:
            # rasterio's "Read failed. See previous exception for details." of a read that
            # no reader wrapped: GDAL's reasons are down the chain (they name the file).
            from ..geo.raster import read_failure

            fail(read_failure(e))
        fail(f"{e.filename or ''}: {e.strerror or e}".lstrip(": "))
    except Exception as e:  # last resort: no traceback for the user
        if os.environ.get("GEOREG_DEBUG"):
            raise
        msg = " ".join(str(e).split()) or "(no message)"
        fail(
            f"internal error ({type(e).__name__}: {msg}); please report it "
            "(GEOREG_DEBUG=1 shows the traceback)",
            EXIT_INTERNAL,
        )


class LazyCommand(NamedTuple):
    """A command of :class:`LazyGroup`, imported when it is run or asked for its help."""

    target: str  #: ``"module:attribute"`` of the click command (module relative to georeg.cli)
    summary: str  #: the first paragraph of its help, for ``georeg --help``


class LazyGroup(click.Group):
    """A click group whose commands are imported on first use (click's "lazy loading"
    pattern): ``georeg --help`` lists them from :attr:`lazy_commands` without importing
    numpy, OpenCV, rasterio or numba, and ``georeg CMD`` imports CMD's module alone.

    A command that uses numba kernels imports only click and the standard library with its
    module; its callback checks its own inputs, announces a cold kernel cache
    (:func:`georeg._jit.announce_cold_cache`) and only then imports the modules that use the
    kernels, so that a cold first run says so within its first second and a bad input is
    still the only line on stderr.
    """

    def __init__(self, *args: Any, lazy_commands: dict[str, LazyCommand], **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.lazy_commands = dict(lazy_commands)
        #: Seconds each loaded command's import took (``solve --verbose`` reports it).
        self.load_seconds: dict[str, float] = {}

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*super().list_commands(ctx), *self.lazy_commands})

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name in self.lazy_commands and cmd_name not in self.commands:
            self.add_command(self._load(cmd_name), cmd_name)
        return super().get_command(ctx, cmd_name)

    def _load(self, name: str) -> click.Command:
        import importlib
        import time

        spec = self.lazy_commands[name]
        module, attr = spec.target.split(":")
        t0 = time.perf_counter()
        cmd = getattr(importlib.import_module(module, __name__), attr)
        self.load_seconds[name] = time.perf_counter() - t0
        if not isinstance(cmd, click.Command):
            raise TypeError(f"{spec.target} is not a click command")
        return cmd

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """As click's, with the summaries of commands not loaded yet from the table."""

        def short_help(name: str, limit: int) -> str:
            cmd = self.commands.get(name)
            if cmd is None:  # a stand-in with the same help: click shortens it the same way
                cmd = click.Command(name, help=self.lazy_commands[name].summary)
            return cmd.get_short_help_str(limit)

        names = [
            n
            for n in self.list_commands(ctx)
            if (n in self.commands and not self.commands[n].hidden)
            or (n not in self.commands and n in self.lazy_commands)
        ]
        if names:
            limit = formatter.width - 6 - max(len(n) for n in names)
            with formatter.section("Commands"):
                formatter.write_dl([(n, short_help(n, limit)) for n in names])


#: The commands: name -> where it is and its one-line summary (tests/test_cli_lazy.py checks
#: that each summary is its command's own).
COMMANDS: dict[str, LazyCommand] = {
    "resect": LazyCommand(
        ".resect:resect_command",
        "Locate the camera from CORRESPONDENCES (CSV: id,X,Y,Z,x,y[,sigma_px]).",
    ),
    "solve": LazyCommand(
        ".solve:solve_command",
        "Find where PHOTO was taken from, using ORTHO and DEM.",
    ),
    "demo": LazyCommand(
        ".solve:demo_command",
        "Run the whole pipeline on the bundled sample scene and compare with the truth.",
    ),
    "synth": LazyCommand(
        ".synth:synth_command",
        "Render the photo a camera at --pose would take of the ortho draped on the DEM.",
    ),
    "ortho": LazyCommand(
        ".ortho:ortho_command",
        "Orthorectify PHOTO onto the DEM with a known pose, write a GeoTIFF.",
    ),
    "flight": LazyCommand(".flight:flight_command", "Georegister every photo of a flight."),
    "selftest": LazyCommand(
        ".selftest:selftest_command",
        "Compile every numerical kernel (once; cached) and solve a sample photo.",
    ),
    "regress": LazyCommand(
        ".regress:regress_command",
        "Run the regression suites and write a report folder.",
    ),
}


@click.group(
    cls=LazyGroup,
    lazy_commands=COMMANDS,
    context_settings={"help_option_names": ["-h", "--help"]},
)
@click.version_option(package_name="georeg")
def cli() -> None:
    """georeg: find where an aerial photo was taken from (RANSAC location determination)."""


#: Why a command got more arguments than it takes: an unquoted pattern (``photos/*.jpg``),
#: which the shell expanded into every photo.
_EXTRA_ARGUMENTS = {
    "flight": (
        ": PHOTOS is one folder, pattern or file, and an unquoted pattern is expanded by the "
        "shell into every photo; quote it ('photos/*.jpg') or give the folder"
    ),
    "solve": ": solve locates one PHOTO (an unquoted pattern expands to every photo); "
    "georeg flight georegisters several",
    "ortho": ": ortho rectifies one PHOTO (an unquoted pattern expands to every photo)",
}


def _extra_arguments_hint(e: click.UsageError) -> str:
    """The likely cause of click's "Got unexpected extra argument(s)", or ""."""
    if e.ctx is None or "unexpected extra argument" not in e.format_message():
        return ""
    return _EXTRA_ARGUMENTS.get(e.ctx.command.name or "", "")


def main(argv: list[str] | None = None) -> int:
    """Console-script entry point: the exit status (0 ok, 2 bad input/usage, 1 internal,
    130 interrupted)."""
    try:
        rv = cli.main(args=argv, prog_name="georeg", standalone_mode=False)
    except click.exceptions.NoArgsIsHelpError as e:
        e.show()  # bare ``georeg``: the help text
        return e.exit_code
    except click.UsageError as e:
        # One line like every other error, naming the option and value (click's message).
        hint = f" (see '{e.ctx.command_path} --help')" if e.ctx is not None else ""
        message = " ".join(e.format_message().split()) + _extra_arguments_hint(e)
        click.echo(f"georeg: error: {message}{hint}", err=True)
        return e.exit_code
    except click.ClickException as e:
        click.echo(f"georeg: error: {' '.join(e.format_message().split())}", err=True)
        return e.exit_code
    except click.exceptions.Abort as e:
        # Ctrl-C (click turns KeyboardInterrupt into Abort, after a newline that ends the
        # terminal's ^C): one line, no traceback, the status of an interrupted process.
        why = "interrupted" if isinstance(e.__cause__, KeyboardInterrupt) else "aborted"
        click.echo(f"georeg: {why}", err=True)
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:  # outside click's own handling
        click.echo("\ngeoreg: interrupted", err=True)
        return EXIT_INTERRUPTED
    except SystemExit as e:
        return int(e.code or 0) if not isinstance(e.code, str) else EXIT_USAGE
    return rv if isinstance(rv, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
