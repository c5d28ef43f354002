"""Sizes estimated before anything is allocated: a run or sweep that cannot fit is refused up front.

A run's log holds about :data:`LOG_ARRAYS` arrays of (T, n) float64 (T = duration/dt + 1
samples), and a disturbance is evaluated at every RK4 stage time ((2·substeps·steps + 1, n));
a chunk of B samples holds B of each at once. A sweep keeps every per-sample record in memory
(:data:`RECORD_BYTES` each) to summarise them. Each estimate is compared with the memory the
system has available now (``MemAvailable`` of /proc/meminfo, else the physical memory), and
the simulated RK4 steps of one run with :data:`MAX_RK4_STEPS`, so that ``--duration 1e9`` or
``substeps = 1e8`` fail in one line at once instead of after minutes.
"""

from __future__ import annotations

import os

from ..errors import ConfigError

__all__ = [
    "LOG_ARRAYS", "MAX_COUNT", "MAX_POSTURES", "MAX_RK4_STEPS", "MAX_SEED", "RECORD_BYTES", "available_memory",
    "check_count", "check_run_size", "check_samples", "check_seed",
]  # fmt: skip

#: (T, n) float64 arrays a run holds while it runs and is logged (state, desired q/v/a,
#: errors, torques commanded and applied, controller internals, copies made for the log).
LOG_ARRAYS = 16
#: RK4 steps (steps × substeps) one run may take: beyond, a run would take hours.
MAX_RK4_STEPS = 10**10
#: Memory of one sweep record (JSON-ready dict of ~40 values and lists) and its summary share.
RECORD_BYTES = 4096


def available_memory() -> int:
    """Bytes of memory available to new allocations now (best effort)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 1 << 62


def _gb(x: float) -> str:
    return f"{x / 1e9:.3g} GB"


def check_run_size(
    *, duration: float, dt: float, substeps: int, n: int, disturbance: bool = True, batch: int = 1
) -> None:
    """Refuse a run (or a chunk of ``batch`` runs) of ``n`` DOF that cannot fit or finish.

    Raises:
        ConfigError: the duration is shorter than dt, the log or the disturbance samples would
            not fit in the available memory, or one run would take more than MAX_RK4_STEPS.
    """
    if duration < dt:
        raise ConfigError(f"duration ({duration:g} s) is shorter than dt ({dt:g} s): nothing would be simulated")
    steps = duration / dt  # float: may be huge
    rk4 = steps * substeps
    if rk4 > MAX_RK4_STEPS:
        raise ConfigError(
            f"duration {duration:g} s at dt = {dt:g} s with {substeps} substep(s) is {rk4:.3g} RK4 steps per run "
            f"(at most {MAX_RK4_STEPS:.0e}); shorten the duration or lower substeps"
        )
    need = 8.0 * n * batch * (LOG_ARRAYS * (steps + 1) + ((2 * rk4 + 1) if disturbance else 0))
    have = available_memory()
    if need > have:
        raise ConfigError(
            f"a run of {duration:g} s at dt = {dt:g} s ({steps + 1:.3g} samples × {n} joints"
            + (f" × {batch} in a chunk" if batch > 1 else "")
            + f") needs about {_gb(need)}, {_gb(have)} are available; shorten the duration"
            + (" or lower --batch" if batch > 1 else "")
        )


def check_samples(samples: int) -> None:
    """Refuse a sweep whose records cannot be held in memory.

    Raises:
        ConfigError: ``samples × RECORD_BYTES`` exceeds the available memory.
    """
    need = float(samples) * RECORD_BYTES
    have = available_memory()
    if need > have:
        raise ConfigError(
            f"{samples} samples need about {_gb(need)} for their records, {_gb(have)} are available; "
            "sweep fewer samples (several sweeps with other seeds add up)"
        )


#: The most posture samples any estimate draws (bounds of M⁻¹, automatic controller estimates):
#: beyond it the memory of the samples and hours of CPU, not a better bound.
MAX_POSTURES = 10**7

#: The largest count a config may ask for elsewhere (disturbance components, delay samples, …).
MAX_COUNT = 10**7

#: Seeds are what numpy's generators take: integers in [0, 2**63).
MAX_SEED = 2**63 - 1


def check_seed(x, key: str) -> int:
    """``x`` as a seed: an integer in [0, 2**63) (not a bool, not a float), or a one-line ConfigError."""
    if isinstance(x, bool) or not isinstance(x, int) or not 0 <= x <= MAX_SEED:
        raise ConfigError(f"{key} must be an integer ≥ 0, got {x!r}")
    return x


def check_count(x, key: str, *, least: int = 1, most: int = MAX_COUNT) -> int:
    """``x`` as a count: an integer in [least, most] (not a bool, not a float), or a one-line ConfigError."""
    if isinstance(x, bool) or not isinstance(x, int) or not least <= x <= most:
        raise ConfigError(f"{key} must be an integer in [{least}, {most:g}], got {x!r}")
    return x
