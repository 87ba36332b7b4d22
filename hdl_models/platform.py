"""The platform section of a design (``[platform]``): clock, target device, frame workload.

One :class:`PlatformConfig` says what the front end runs on and how much work one image brings;
the timing and resource models (:mod:`hdl_models.timing`) read it together with the block
sections (``fft``, ``fft_match``, ``warp``, ``ncc``) of the same
:class:`~hdl_models.config.FrontendConfig`. This module imports no numba.

Clocks
------
``platform.clock_mhz`` is the design clock: the FFT engine and the whole ``fft_match`` datapath
(score, peak search) run on it, and so does anything without a clock of its own. The ``warp`` and
``ncc`` sections carry their own ``clock_mhz`` (an engine may sit in its own clock domain, e.g. a
correlator closed at a higher rate than the FFT): the timing model runs each of those engines at
its own clock, converts every block to seconds, and ``visinav rate`` names each block's clock and
flags a block whose clock differs from the platform's. With the defaults all three are 150 MHz,
one clock domain.

Target devices
--------------
:data:`DEVICES` lists the devices a design can name, with the counts the resource check uses and
the data sheet they come from. BRAM is counted in 18-Kib halves (a 36-Kib block RAM of the 7
series, Virtex-5 and UltraScale splits into two independent 18-Kib RAMs), so ``bram18`` is twice
the data sheet's 36-Kb block count.

Frame workload
--------------
What one descent image asks of the front end (docs/design.md, "The closed loop, one image"):
``fft_matches_per_frame`` FFT map matches (each preceded by the warp of its template, the
``fft_match.template_size`` square, to map scale), ``ml_templates_per_frame`` mapped-landmark
templates and ``of_templates_per_frame`` feature-tracking templates, each warped
(``ncc.template_size`` square) and searched by the correlator in a ``ncc.window_size`` window.
The paper gives up to 80 MLs per image; it gives no OF count - 50 is this workbench's assumption
(Harris corners tracked over a window of N = 20 poses need a few tens per image), stated here so a
study can change it.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, fields

from fixedpoint.errors import ConfigError

from .contracts.common import check_bool, check_int, check_number


class DesignError(ConfigError):
    """A design that cannot be built: resources beyond the device, parallelism that does not fit
    the sizes, a word a block cannot take. The message names the field to change."""


@dataclass(frozen=True)
class DeviceSpec:
    """One FPGA: the hard resources the resource model counts, and where the numbers come from.

    Attributes
    ----------
    name, family : str
    dsp : int
        DSP slices (each one signed ``dsp_a`` x ``dsp_b`` multiplier with a 48-bit post-adder).
    dsp_a, dsp_b : int
        Signed operand widths of one DSP multiplier (DSP48E/E1: 25 x 18; DSP48E2: 27 x 18).
    bram18 : int
        18-Kib block RAMs (twice the 36-Kb blocks of the data sheet).
    acc_bits : int
        Width of the DSP post-adder/accumulator (48 on every device here).
    space : str
        Radiation qualification, for reports ("commercial", "rad-hard", "rad-tolerant").
    source : str
        The data sheet the counts come from.
    """

    name: str
    family: str
    dsp: int
    dsp_a: int
    dsp_b: int
    bram18: int
    acc_bits: int
    space: str
    source: str

    @property
    def bram_kbit(self) -> float:
        """Block RAM of the device in Kib (18 Kib per BRAM18)."""
        return 18.0 * self.bram18


#: The devices a design can name in ``platform.device``.
DEVICES = {
    d.name: d
    for d in (
        DeviceSpec("XC7K325T", "Kintex-7", dsp=840, dsp_a=25, dsp_b=18, bram18=890, acc_bits=48,
                   space="commercial",
                   source="AMD/Xilinx DS180, 7 Series FPGAs Data Sheet: Overview, Kintex-7 table: "
                          "840 DSP48E1 slices, 445 36-Kb block RAMs (16,020 Kb)"),
        DeviceSpec("XQR5VFX130", "Virtex-5QV", dsp=320, dsp_a=25, dsp_b=18, bram18=596, acc_bits=48,
                   space="rad-hard",
                   source="AMD/Xilinx DS192, Radiation-Hardened, Space-Grade Virtex-5QV Family Overview: "
                          "320 DSP48E slices, 298 36-Kb block RAMs (10,728 Kb)"),
        DeviceSpec("XQRKU060", "Kintex UltraScale (space grade)", dsp=2760, dsp_a=27, dsp_b=18, bram18=2160,
                   acc_bits=48, space="rad-tolerant",
                   source="AMD/Xilinx DS890, UltraScale Architecture and Product Data Sheet: Overview, "
                          "KU060: 2,760 DSP48E2 slices, 1,080 36-Kb block RAMs (38.0 Mb)"),
    )
}


class Schedule(enum.Enum):
    """How the blocks of one frame share time.

    PIPELINED   engines run concurrently where the data allow: the template warp and the
                correlator form a two-stage pipeline over the templates, and the OF templates
                (which do not depend on the map match) run while the FFT engine matches.
    SEQUENTIAL  one block at a time, each template warped then correlated: the conservative bound.
    """

    PIPELINED = "pipelined"
    SEQUENTIAL = "sequential"


class Placement(enum.Enum):
    """Where the FFT matcher's M x M buffers (transpose memory, spectra, score surface) live."""

    AUTO = "auto"  # block RAM when the whole design then fits the device, else external memory
    BRAM = "bram"
    EXTERNAL = "external"


def _integer(default: int, lo: int, hi: int):
    """A platform field that must be an integer in lo..hi (checked by ``__post_init__``)."""
    return field(default=default, metadata={"check": lambda name, v: check_int("platform", name, v, lo, hi)})


def _number(default: float, lo: float, hi: float):
    """A platform field that must be a finite number in (lo, hi]."""
    return field(default=default, metadata={"check": lambda name, v: check_number("platform", name, v, lo, hi)})


#: the most of one kind of work an image may bring (FFT matches, templates, transforms)
MAX_PER_FRAME = 100_000


def _per_frame(default: int):
    """A count of work items per image, 0..MAX_PER_FRAME."""
    return _integer(default, 0, MAX_PER_FRAME)


@dataclass(frozen=True)
class PlatformConfig:
    """The platform a front-end design runs on, and the work one image brings.

    Attributes
    ----------
    clock_mhz : float
        Design clock, MHz (default 150): the FFT engine and the ``fft_match`` datapath. ``warp``
        and ``ncc`` run at their own ``clock_mhz`` (see the module docstring). (0, 1000]: no hard
        block of these devices runs near 1 GHz, so a larger value is a typo.
    device : str
        Target device, a key of :data:`DEVICES` (default ``XC7K325T``, Kintex-7: 840 DSP48E1,
        890 BRAM18; ``XQR5VFX130`` Virtex-5QV rad-hard; ``XQRKU060`` Kintex UltraScale).
    max_utilization : float
        Fraction of the device's DSP slices and block RAM a design may use, (0, 1] (default 1.0;
        0.8 is a common routability margin).
    target_rates_hz : tuple of float
        Image rates the front end must sustain, Hz (default (5.0, 20.0): the paper's predicted
        5-20 Hz FFT matching).
    fft_matches_per_frame : int
        FFT map matches per image (default 1: one large template per image while the pose is
        uncertain), each preceded by the warp of its template.
    map_spectra_per_frame : int
        Map-window spectra computed per image (default 0: the spectrum, box sums and reciprocal
        square roots of each map window are precomputed and stored with the map).
    ml_templates_per_frame : int
        Mapped-landmark templates per image (default 80, the paper's "up to 80 MLs per image").
    of_templates_per_frame : int
        Opportunistic-feature templates per image (default 50; an assumption, see the module
        docstring).
    fft2_per_frame : int
        Stand-alone 2-D transforms of the ``fft`` section per image (default 0: the front end's
        FFT work is the matcher's, on ``fft_match.fft``).
    fft_cores : int
        FFT core instances that share the rows (then the columns) of a 2-D transform (default 1),
        each with its own transpose-memory port; a power of two dividing the transform size.
        The score datapath has as many lanes.
    fft_stage_pipeline : int
        Register stages of one radix-2 butterfly stage: complex multiplier (DSP48: A/B, M and P
        registers), post-adder and rounding (default 6). Latency only.
    fft_skip_zero_rows : bool
        The template's row pass transforms only its T non-zero rows of the M x M zero-padded
        frame (default True): zero rows transform to zero with no shift in every scaling mode, so
        the column pass reads zeros for them - the same bits (the model skips them too).
    ncc_mac_fold : int
        Clocks per correlation position of one correlator lane (default 1: a full T x T MAC array
        per lane). Folding by f keeps T*T/f multipliers and accumulates over f clocks; f must
        divide ncc.template_size**2.
    schedule : Schedule
        ``pipelined`` (default) or ``sequential``, see :class:`Schedule`.
    image_width, image_height : int
        Descent image, px (default 768 x 484, the paper's camera): the frame buffers.
    frame_buffers : int
        Descent images held in block RAM, 1..8 (default 2: the current image, whose 2 x 2-banked
        copy gives the warp its four taps per clock, and the previous one, which holds the OF
        search windows; with 1 the OF windows come from external memory like the ML windows).
    memory : Placement
        Where the matcher's M x M buffers live (default ``auto``).
    ext_mem_gbyte_s : float
        Peak bandwidth of the external memory, GB/s (default 12.8: a 64-bit DDR3-1600 SODIMM,
        1600 MT/s x 8 B, as on the KC705 board).
    ext_mem_efficiency : float
        Sustained fraction of that peak for the transpose's strided bursts, (0, 1] (default 0.7).
    ext_mem_mbyte : float
        External memory capacity, MiB (default 1024, the KC705's 1 GB SODIMM).
    dsp_pipeline : int
        Register stages of one DSP product (default 3: A/B, M, P). Latency only.
    bram_read_latency : int
        Clocks from block-RAM address to data (default 2, output register on). Latency only.
    lutram_max_depth : int
        Memories at most this deep go to distributed RAM (LUTs), not block RAM (default 64).
    """

    clock_mhz: float = _number(150.0, 0.0, 1000.0)
    device: str = "XC7K325T"
    max_utilization: float = _number(1.0, 0.0, 1.0)
    target_rates_hz: tuple[float, ...] = (5.0, 20.0)
    fft_matches_per_frame: int = _per_frame(1)
    map_spectra_per_frame: int = _per_frame(0)
    ml_templates_per_frame: int = _per_frame(80)
    of_templates_per_frame: int = _per_frame(50)
    fft2_per_frame: int = _per_frame(0)
    fft_cores: int = _integer(1, 1, 64)
    fft_stage_pipeline: int = _integer(6, 1, 64)
    fft_skip_zero_rows: bool = True
    ncc_mac_fold: int = _integer(1, 1, 65536)
    schedule: Schedule = Schedule.PIPELINED
    image_width: int = _integer(768, 16, 16384)
    image_height: int = _integer(484, 16, 16384)
    frame_buffers: int = _integer(2, 1, 8)
    memory: Placement = Placement.AUTO
    ext_mem_gbyte_s: float = _number(12.8, 0.0, 10_000.0)
    ext_mem_efficiency: float = _number(0.7, 0.0, 1.0)
    ext_mem_mbyte: float = _number(1024.0, 0.0, 1e7)
    dsp_pipeline: int = _integer(3, 1, 16)
    bram_read_latency: int = _integer(2, 1, 8)
    lutram_max_depth: int = _integer(64, 0, 1024)

    def __post_init__(self):
        for f in fields(self):  # the ranges declared with the fields
            if "check" in f.metadata:
                f.metadata["check"](f.name, getattr(self, f.name))
        if not isinstance(self.device, str) or self.device.upper() not in DEVICES:
            raise ConfigError(f"platform.device {self.device!r} is not a known device (known: "
                              f"{', '.join(DEVICES)})")
        object.__setattr__(self, "device", self.device.upper())
        rates = tuple(self.target_rates_hz)
        object.__setattr__(self, "target_rates_hz", rates)
        if not rates:
            raise ConfigError("platform.target_rates_hz needs at least one rate")
        for i, r in enumerate(rates):
            check_number("platform", f"target_rates_hz[{i}]", r, 0.0, 1e6)
        if self.fft_cores & (self.fft_cores - 1):
            raise ConfigError(f"platform.fft_cores must be a power of two (the rows of a 2-D transform "
                              f"are dealt to the cores), got {self.fft_cores}")
        check_bool("platform", "fft_skip_zero_rows", self.fft_skip_zero_rows)
        for name, cls in (("schedule", Schedule), ("memory", Placement)):
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"platform.{name} must be one of {', '.join(m.name for m in cls)}")

    @property
    def spec(self) -> DeviceSpec:
        """The target device's :class:`DeviceSpec`."""
        return DEVICES[self.device]

    @property
    def clock_hz(self) -> float:
        return self.clock_mhz * 1e6
