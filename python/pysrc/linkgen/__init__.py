"""linkgen: generated wheel-loader dynamics over numpy arrays.

The generated kinematics (Phi_k2, Eq. 14) and estimators (Phi_d2, Eq. 42) of
every linkage compiled into the package, called once per sample from Rust with
the GIL released. Every argument is a 1-D array (a scalar is accepted for the
load direction ``phi_r`` and the pitch ``phi0``); float64 arrays are read in
place, other real dtypes are converted once. Each call returns a dict of
columns that ``pandas.DataFrame`` or ``polars.DataFrame`` take as they are,
with a ``status`` column: ``ok``, or the CLI's reason (``no_assembly:P-J-K``,
``bad_input:non_finite``, ``singular``). The values of a sample that is not
``ok`` are NaN, and only then.

    >>> import linkgen
    >>> lk = linkgen.Linkage("reverse_six_bar")
    >>> out = lk.variant("model_f").phi_d2(s_v=..., l_lift=..., ...)

``estimate(frame, ...)`` runs the CLI's whole ``estimate`` on a log given as
columns: the data-chosen Savitzky-Golay filter, the conditioning, the 1 sigma
and the statuses, with the CLI's output columns.
"""

from __future__ import annotations

import numpy as np

from . import _core

__all__ = ["Linkage", "Variant", "estimate", "linkages", "default_linkage", "MOTION", "__version__"]
__version__ = _core.__version__

#: The drive-space motion columns, as in the CLI's logs (docs/estimate.md).
MOTION = tuple(_core.MOTION)


def linkages() -> list[str]:
    """Names of the linkages compiled into the package."""
    return list(_core.linkages())


def default_linkage() -> str:
    """The linkage the CLI runs when given no spec."""
    return _core.default_linkage()


def _as_column(name: str, x, n: int | None, scalar_ok: bool) -> np.ndarray:
    """A contiguous float64 1-D array, without a copy when `x` already is one."""
    a = np.asarray(x)
    if a.ndim == 0 and scalar_ok and n is not None:
        a = np.full(n, a, dtype=np.float64) if a.dtype.kind in "fiu" else a
    if a.dtype.kind not in "fiu":
        raise ValueError(f"`{name}`: expected real numbers (float64), got dtype {a.dtype}")
    if a.ndim != 1:
        raise ValueError(f"`{name}`: expected a 1-D array, got shape {a.shape}")
    return np.ascontiguousarray(a, dtype=np.float64)


def _columns(names, values: dict, scalars=()) -> list[np.ndarray]:
    missing = [k for k in names if values.get(k) is None]
    if missing:
        raise ValueError(f"missing argument(s): {', '.join(missing)}")
    arrays = [_as_column(k, values[k], None, False) for k in names if k not in scalars]
    n = len(arrays[0]) if arrays else None
    out = {k: a for k, a in zip([k for k in names if k not in scalars], arrays)}
    for k in scalars:
        out[k] = _as_column(k, values[k], n, True)
    return [out[k] for k in names]


def _with_status(d: dict) -> dict:
    codes = d.pop("status_code")
    names = np.asarray(d.pop("status_names"))
    d["status"] = names[codes]
    return d


class Variant:
    """One model variant of one linkage (Models 1, 2, 3, N, F, ...)."""

    def __init__(self, core):
        self._core = core

    @property
    def name(self) -> str:
        return self._core.name

    @property
    def linkage(self) -> str:
        return self._core.linkage

    def __repr__(self) -> str:
        return f"Variant({self.linkage!r}, {self.name!r})"

    def phi_d2(self, *, phi_r, phi0=0.0, f_lift, f_tilt, **motion) -> dict:
        """Phi_d2 (Eq. 42): F_vehicle, F_buck,x0, F_buck,y0 (N) and 3M_buck (N m).

        Keyword arrays: the nine drive-space columns of ``MOTION`` (m, m/s,
        m/s^2), ``f_lift`` and ``f_tilt`` (N, positive extends), ``phi_r`` (the
        load direction in O0, rad) and ``phi0`` (the pitch, rad; default 0).
        """
        unknown = sorted(set(motion) - set(MOTION))
        if unknown:
            raise ValueError(f"unknown argument(s): {', '.join(unknown)}; the motion columns are {', '.join(MOTION)}")
        values = dict(motion, f_lift=f_lift, f_tilt=f_tilt, phi_r=phi_r, phi0=phi0)
        names = tuple(_core.ESTIMATE_INPUTS)
        return _with_status(self._core.phi_d2(_columns(names, values, scalars=("phi_r", "phi0"))))


class Linkage:
    """A generated linkage: its kinematics and its variants."""

    def __init__(self, name: str | None = None):
        self._core = _core.Linkage(name if name is not None else default_linkage())

    @property
    def name(self) -> str:
        return self._core.name

    @property
    def spec_hash(self) -> str:
        return self._core.spec_hash

    def variants(self) -> list[str]:
        return list(self._core.variants())

    def variant(self, name: str) -> Variant:
        return Variant(self._core.variant(name))

    def __repr__(self) -> str:
        return f"Linkage({self.name!r})"

    def phi_k2(self, **motion) -> dict:
        """Phi_k2 (Eq. 14): joint-space motion (s_v, theta2, theta3 and rates) per sample."""
        unknown = sorted(set(motion) - set(MOTION))
        if unknown:
            raise ValueError(f"unknown argument(s): {', '.join(unknown)}; the motion columns are {', '.join(MOTION)}")
        return _with_status(self._core.phi_k2(_columns(MOTION, motion)))


def _table(data):
    """(names, float64 arrays or None, type names) of a frame or a dict of columns."""
    if hasattr(data, "columns"):
        names = list(data.columns)
    elif hasattr(data, "keys"):
        names = list(data.keys())
    else:
        raise ValueError(f"expected a DataFrame or a dict of columns, got {type(data).__name__}")
    arrays, kinds = [], []
    for name in names:
        if not isinstance(name, str):
            raise ValueError(f"column names must be strings, got {name!r}")
        a = np.asarray(data[name])
        if a.ndim != 1:
            raise ValueError(f"column `{name}`: expected a 1-D column, got shape {a.shape}")
        if a.dtype.kind in "fiu":
            arrays.append(np.ascontiguousarray(a, dtype=np.float64))
            kinds.append("")
        else:
            arrays.append(None)
            kinds.append(f"dtype {a.dtype}")
    return names, arrays, kinds


def _flag_words(flags: dict) -> list[str]:
    """The CLI's flags as words: ``sigma_length=1e-4`` is ``--sigma-length 1e-4``.

    A float is written with ``repr`` (shortest round trip), so the CLI's parser
    reads back the same double; ``True`` is a switch, ``None`` and ``False`` omit it.
    """
    words = []
    for key, value in flags.items():
        if value is None or value is False:
            continue
        words.append("--" + key.replace("_", "-"))
        if value is not True:
            words.append(repr(float(value)) if isinstance(value, (float, np.floating)) else str(value))
    return words


def estimate(data, *, spec: str | None = None, label: str = "columns", **flags) -> dict:
    """The CLI's ``linkgen estimate`` on a log given as columns.

    ``data`` is a pandas or polars DataFrame or a dict of 1-D arrays with the
    CLI's log columns (``t``, ``s_v`` or ``v_vehicle``, ``l_lift``, ``l_tilt``,
    ``f_lift``/``f_tilt`` or the four pressures, optional ``phi0``, ``phi_r`` and
    derivative columns; extra columns are ignored). ``spec`` is a linkage
    compiled into the package (default: the CLI's default) or a spec file.
    Every other keyword is a CLI flag with ``_`` for ``-``: ``variant``,
    ``sigma_length``, ``sigma_pressure``, ``sigma_force``, ``sigma_sv``,
    ``sigma_phi0``, ``sd``, ``bar``, ``phi0``, ``phi_r`` (a number, or a string
    such as ``"4pi/3"``), ``window``, ``order``, ``max_cond``, ``max_sd_buck``,
    ``max_sd_share``, ``max_pressure``, ``params``.

    Returns a dict of numpy columns named as the CLI's output: ``t``,
    ``f_vehicle``, ``f_buck_x0``, ``f_buck_y0``, ``m_buck3``, ``status``
    (strings), the ``sd_*`` columns when a 1 sigma is asked for, and ``cond``.
    A value is NaN exactly where the CLI's CSV cell is empty. Bad input raises
    ``ValueError`` with the CLI's message (rows count from 1; ``label`` stands
    for the file name). The GIL is released while it runs.
    """
    names, arrays, kinds = _table(data)
    d = _core.estimate(names, arrays, kinds, spec, _flag_words(flags), label)
    codes = d.pop("status_code")
    status = np.asarray(d.pop("status_names"))[codes]
    out = {}
    for name, values in d.items():
        out[name] = values
        if name == "m_buck3":
            out["status"] = status
    return out
