"""Compile, size, run and time generated firmware (host gcc, arm-none-eabi-gcc, qemu).

This is tooling around the generated C, used by ``navtool export-firmware`` (host
timing), the tests and ``benchmarks/bench_firmware.py``; none of it ends up in the
firmware. Every function returns ``None`` or raises :class:`FirmwareBuildError` when a
tool is missing or fails; callers decide whether that is fatal.

Host: :func:`compile_host_library` builds the controller plus ``host_harness.c`` into a
shared library that :class:`HostController` drives through ctypes.

Cortex-M4F: :func:`arm_object_size` compiles the controller alone and reads
``arm-none-eabi-size``; :func:`run_on_qemu` links it with a minimal start-up file and
linker script (``templates/arm_startup.c``, ``arm_mps2.ld``), runs it under
``qemu-system-arm -M mps2-an386`` with semihosting and ``-icount shift=0``, and returns
the outputs as float bit patterns together with an instruction count per step: with
``-icount shift=0`` qemu advances its virtual clock by 1 ns per guest instruction, the
SysTick timer counts that clock, and a calibration loop of known length (2 instructions
per iteration) converts SysTick ticks to instructions.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from navtool.errors import NavtoolError

__all__ = [
    "FirmwareBuildError",
    "HOST_WARNING_FLAGS",
    "ARM_FLAGS",
    "find_tool",
    "write_files",
    "compile_check",
    "compile_host_library",
    "HostController",
    "object_sizes",
    "arm_object_size",
    "run_on_qemu",
]

HOST_WARNING_FLAGS = ("-std=c99", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror", "-pedantic",
                      "-Wconversion", "-Wdouble-promotion", "-Wshadow", "-Wstrict-prototypes",
                      "-Wmissing-prototypes")
ARM_FLAGS = ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard")
_CALIBRATION_LOOPS = 200_000


class FirmwareBuildError(NavtoolError, RuntimeError):
    """A compiler, linker or emulator run failed (its output is in the message)."""


def find_tool(name: str) -> str | None:
    """Path of an executable on PATH, or ``None``."""
    return shutil.which(name)


def _template_path(name: str) -> Path:
    return Path(str(resources.files("navtool.firmware").joinpath("templates", name)))


def write_files(files: dict[str, str], directory: Path) -> Path:
    """Write generated files into ``directory`` (created) and return it."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (directory / name).write_text(text, encoding="ascii")
    return directory


def _run(cmd: list[str], timeout: float = 300.0) -> str:
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise FirmwareBuildError(f"{cmd[0]} failed: {exc}") from exc
    if done.returncode != 0:
        raise FirmwareBuildError(
            f"{' '.join(cmd)} exited {done.returncode}:\n{done.stdout}{done.stderr}")
    return done.stdout + done.stderr


def compile_check(directory: Path, compiler: str = "gcc", flags: tuple[str, ...] = (),
                  opt: str = "-O2") -> str:
    """Compile ``navtool_controller.c`` to an object with -Werror; return the warnings text.

    Raises
    ------
    FirmwareBuildError
        On any diagnostic (warnings are errors) or a missing compiler.
    """
    directory = Path(directory)
    exe = find_tool(compiler)
    if exe is None:
        raise FirmwareBuildError(f"{compiler} not found")
    out = directory / "navtool_controller.o"
    return _run([exe, *HOST_WARNING_FLAGS, opt, *flags, "-c",
                 str(directory / "navtool_controller.c"), "-o", str(out)])


def compile_host_library(directory: Path, *, sanitize: bool = False,
                         compiler: str = "gcc", opt: str = "-O2") -> Path:
    """Build controller + host harness into ``libnavtool_fw.so`` in ``directory``.

    With ``sanitize`` the library is built with ``-fsanitize=address,undefined`` and
    ``-fno-sanitize-recover=all`` (an error aborts); it must then be loaded in a process
    that preloads the sanitizer runtime (see :func:`sanitizer_preload`).
    """
    directory = Path(directory)
    exe = find_tool(compiler)
    if exe is None:
        raise FirmwareBuildError(f"{compiler} not found")
    harness = directory / "host_harness.c"
    shutil.copyfile(_template_path("host_harness.c"), harness)
    lib = directory / ("libnavtool_fw_san.so" if sanitize else "libnavtool_fw.so")
    extra = (["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g",
              "-fno-omit-frame-pointer"] if sanitize else [])
    _run([exe, *HOST_WARNING_FLAGS, opt, "-fPIC", "-shared", *extra,
          "-I", str(directory), str(directory / "navtool_controller.c"), str(harness),
          "-o", str(lib), "-lm"])
    return lib


def sanitizer_preload(compiler: str = "gcc") -> str:
    """The ASan runtime to put in LD_PRELOAD when loading a sanitized library."""
    exe = find_tool(compiler)
    if exe is None:
        raise FirmwareBuildError(f"{compiler} not found")
    return _run([exe, "-print-file-name=libasan.so"]).strip()


class HostController:
    """The compiled controller, driven through ctypes.

    Parameters
    ----------
    library
        Path of a library built by :func:`compile_host_library`.
    """

    def __init__(self, library: Path):
        self._lib = ctypes.CDLL(str(library))
        self.state_dim = int(self._lib.navtool_harness_state_dim())
        self.input_dim = int(self._lib.navtool_harness_input_dim())
        self.num_legs = int(self._lib.navtool_harness_num_legs())
        fp = ctypes.POINTER(ctypes.c_float)
        ip = ctypes.POINTER(ctypes.c_int)
        self._lib.navtool_harness_batch.argtypes = [ctypes.c_int, fp, ip, fp, ip]
        self._lib.navtool_harness_batch.restype = None
        self._lib.navtool_harness_bench.argtypes = [ctypes.c_int, fp, ctypes.c_int, ctypes.c_int]
        self._lib.navtool_harness_bench.restype = ctypes.c_double
        self._lib.navtool_harness_baseline.argtypes = [ctypes.c_int, fp, ctypes.c_int]
        self._lib.navtool_harness_baseline.restype = ctypes.c_double

    def step(self, leg: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``navtool_step`` for each (leg, q): returns (status, leg after, u)."""
        q32 = np.ascontiguousarray(np.atleast_2d(q), dtype=np.float32)
        if q32.shape[1] != self.state_dim:
            raise ValueError(f"states need {self.state_dim} columns")
        n = q32.shape[0]
        legs = np.ascontiguousarray(np.broadcast_to(leg, (n,)), dtype=np.intc).copy()
        u = np.zeros((n, self.input_dim), dtype=np.float32)
        status = np.zeros(n, dtype=np.intc)
        self._lib.navtool_harness_batch(
            n, q32.ctypes.data_as(ctypes.POINTER(ctypes.c_float)),
            legs.ctypes.data_as(ctypes.POINTER(ctypes.c_int)),
            u.ctypes.data_as(ctypes.POINTER(ctypes.c_float)),
            status.ctypes.data_as(ctypes.POINTER(ctypes.c_int)))
        return status.astype(np.int64), legs.astype(np.int64), u

    def baseline_ns(self, q: np.ndarray, reps: int = 100) -> float:
        """Mean ns of a bare bilinear lookup + gain + clip over the same states.

        A yardstick for :meth:`bench_ns` on this machine, measured the same way.
        """
        q32 = np.ascontiguousarray(np.atleast_2d(q), dtype=np.float32)
        return float(self._lib.navtool_harness_baseline(
            q32.shape[0], q32.ctypes.data_as(ctypes.POINTER(ctypes.c_float)), reps))

    def bench_ns(self, q: np.ndarray, leg: int = 0, reps: int = 100) -> float:
        """Mean ns per ``navtool_step`` over ``reps`` passes through the states ``q``."""
        q32 = np.ascontiguousarray(np.atleast_2d(q), dtype=np.float32)
        return float(self._lib.navtool_harness_bench(
            q32.shape[0], q32.ctypes.data_as(ctypes.POINTER(ctypes.c_float)), int(leg), reps))


def object_sizes(obj: Path, size_tool: str = "size") -> dict[str, int]:
    """``text``/``data``/``bss`` of an object file (Berkeley format of ``size``)."""
    exe = find_tool(size_tool)
    if exe is None:
        raise FirmwareBuildError(f"{size_tool} not found")
    lines = _run([exe, str(obj)]).strip().splitlines()
    text, data, bss = (int(v) for v in lines[-1].split()[:3])
    return {"text": text, "data": data, "bss": bss}


def _section_bytes(obj: Path, objdump: str) -> dict[str, int]:
    exe = find_tool(objdump)
    if exe is None:
        raise FirmwareBuildError(f"{objdump} not found")
    out: dict[str, int] = {}
    for line in _run([exe, "-h", str(obj)]).splitlines():
        parts = line.split()
        if len(parts) >= 3 and parts[0].isdigit():
            name, size = parts[1], int(parts[2], 16)
            key = ("rodata" if name.startswith((".rodata", ".data.rel.ro")) else
                   "code" if name.startswith(".text") else
                   "data" if name.startswith(".data") else
                   "bss" if name.startswith(".bss") else None)
            if key:
                out[key] = out.get(key, 0) + size
    return out


def host_code_size(directory: Path, opt: str = "-O2") -> dict[str, int]:
    """Bytes of code (.text) and constant data (.rodata) of the host object."""
    compile_check(directory, opt=opt)
    return _section_bytes(Path(directory) / "navtool_controller.o", "objdump")


def arm_object_size(directory: Path, opt: str = "-O2") -> dict[str, int]:
    """Cortex-M4F object sizes: ``arm-none-eabi-size`` (text, data, bss) plus sections.

    ``text`` from ``size`` includes the const tables (flash); ``code`` and ``rodata``
    split it by section.
    """
    directory = Path(directory)
    obj = directory / "navtool_controller_m4.o"
    exe = find_tool("arm-none-eabi-gcc")
    if exe is None:
        raise FirmwareBuildError("arm-none-eabi-gcc not found")
    _run([exe, *HOST_WARNING_FLAGS, opt, *ARM_FLAGS, "-c",
          str(directory / "navtool_controller.c"), "-o", str(obj)])
    sizes = object_sizes(obj, "arm-none-eabi-size")
    sizes.update(_section_bytes(obj, "arm-none-eabi-objdump"))
    return sizes


@dataclass(frozen=True)
class QemuResult:
    """What the Cortex-M4F harness printed.

    Attributes
    ----------
    status, leg : numpy.ndarray
        Per state, as from ``navtool_step``.
    u : numpy.ndarray
        Inputs, float32, shape ``(N, m)``.
    instructions_per_step : float
        Guest instructions per ``navtool_step`` (mean over the timed passes).
    """

    status: np.ndarray
    leg: np.ndarray
    u: np.ndarray
    instructions_per_step: float


def _states_header(q: np.ndarray, leg: np.ndarray, reps: int) -> str:
    q32 = np.ascontiguousarray(q, dtype=np.float32)
    words = q32.view(np.uint32).ravel()
    body = ",\n".join(
        ", ".join(f"0x{int(w):08x}u" for w in words[i:i + 8]) for i in range(0, words.size, 8))
    legs = ", ".join(str(int(v)) for v in leg)
    return (
        "#include <stdint.h>\n"
        f"#define NAVTOOL_HARNESS_N {q32.shape[0]}\n"
        f"#define NAVTOOL_HARNESS_REPS {reps}\n"
        f"#define NAVTOOL_HARNESS_CALIBRATION {_CALIBRATION_LOOPS}\n"
        f"static const union {{ uint32_t w[{words.size}]; float f[{words.size}]; }}"
        f" navtool_harness_bits = {{ {{\n{body}\n}} }};\n"
        "#define navtool_harness_q (navtool_harness_bits.f)\n"
        f"static const int navtool_harness_leg[{leg.size}] = {{ {legs} }};\n"
    )


def run_on_qemu(directory: Path, q: np.ndarray, leg: np.ndarray, *, reps: int = 4,
                opt: str = "-O2", timeout: float = 240.0) -> QemuResult:
    """Run ``navtool_step`` on the states under qemu's Cortex-M4F (mps2-an386).

    Parameters
    ----------
    directory
        Holds the generated files; the ELF is built there.
    q, leg
        States ``(N, n)`` (rounded to float32) and their starting legs.
    reps
        Timed passes through the states.
    """
    directory = Path(directory)
    gcc = find_tool("arm-none-eabi-gcc")
    qemu = find_tool("qemu-system-arm")
    if gcc is None or qemu is None:
        raise FirmwareBuildError("arm-none-eabi-gcc and qemu-system-arm are needed")
    leg = np.asarray(leg, dtype=np.int64).reshape(-1)
    (directory / "navtool_harness_states.h").write_text(
        _states_header(q, leg, reps), encoding="ascii")
    for name in ("arm_startup.c", "arm_harness.c", "arm_mps2.ld"):
        shutil.copyfile(_template_path(name), directory / name)
    elf = directory / "navtool_m4.elf"
    controller = directory / "navtool_controller_m4.o"
    # the controller as users build it (ISO C99: no FMA contraction), the harness in GNU C
    _run([gcc, *HOST_WARNING_FLAGS, opt, *ARM_FLAGS, "-c",
          str(directory / "navtool_controller.c"), "-o", str(controller)])
    _run([gcc, "-std=gnu99", opt, *ARM_FLAGS, "-ffreestanding", "-nostartfiles",
          "--specs=nosys.specs", "-I", str(directory),
          str(directory / "arm_startup.c"), str(directory / "arm_harness.c"),
          str(controller), "-T", str(directory / "arm_mps2.ld"), "-o", str(elf), "-lm"])
    out = _run([qemu, "-M", "mps2-an386", "-cpu", "cortex-m4", "-nographic", "-monitor", "none",
                "-serial", "none", "-icount", "shift=0",
                "-semihosting-config", "enable=on,target=native", "-kernel", str(elf)],
               timeout=timeout)
    lines = out.splitlines()
    if "EXIT 0" not in lines:
        raise FirmwareBuildError(f"the qemu harness did not finish:\n{out[-2000:]}")
    rows = [ln.split() for ln in lines if ln and not ln.startswith(("T ", "EXIT"))]
    timing = next(ln.split() for ln in lines if ln.startswith("T "))
    m = len(rows[0]) - 2
    words = np.array([[int(v, 16) for v in r] for r in rows], dtype=np.uint64)
    status = words[:, 0].astype(np.uint32).view(np.int32).astype(np.int64)
    legs_after = words[:, 1].astype(np.uint32).view(np.int32).astype(np.int64)
    u = words[:, 2:2 + m].astype(np.uint32).view(np.float32)
    ticks, calib = int(timing[1], 16), int(timing[2], 16)
    per_tick = 2.0 * _CALIBRATION_LOOPS / max(calib, 1)
    per_step = ticks * per_tick / (reps * q.shape[0])
    return QemuResult(status, legs_after, u, float(per_step))


def scratch_dir() -> Path:
    """A fresh temporary directory (the caller removes it)."""
    return Path(tempfile.mkdtemp(prefix="navtool-fw-"))
