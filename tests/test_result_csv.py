"""The column-wise CSV writer against the standard library's csv module writing the same rows
(the FMI cross-check style: quoted names, Python number text, CRLF rows)."""

from __future__ import annotations

import csv

import numpy as np

from cosim.engine.result_csv import write_csv


def _stdlib_csv(path, result: np.ndarray) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.writer(f, quoting=csv.QUOTE_NONNUMERIC)
        writer.writerow(result.dtype.names)
        for row in result.tolist():  # Python floats, ints, bools as ints
            writer.writerow([int(v) if isinstance(v, bool) else v for v in row])


def test_same_bytes_as_the_csv_module(tmp_path):
    rng = np.random.default_rng(1)
    n = 5000  # more than one chunk of rows
    result = np.zeros(n, dtype=[("time", float), ('plant.a "q"[1]', float),
                                ("x32", np.float32), ("count", np.int64), ("flag", np.bool_),
                                ("label", "U6")])
    result["time"] = np.arange(n) * 1e-3
    result['plant.a "q"[1]'] = rng.standard_normal(n) * 10.0 ** rng.integers(-20, 20, n)
    result['plant.a "q"[1]'][:4] = [np.nan, np.inf, -np.inf, -0.0]
    result["x32"] = rng.standard_normal(n)
    result["count"] = rng.integers(-10**12, 10**12, n)
    result["flag"] = rng.random(n) > 0.5
    result["label"] = ["a,b", 'c"d', ""] * (n // 3) + ["e"] * (n % 3)
    write_csv(tmp_path / "ours.csv", result)
    _stdlib_csv(tmp_path / "ref.csv", result)
    assert (tmp_path / "ours.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes()


def test_empty_result_is_the_header(tmp_path):
    result = np.zeros(0, dtype=[("time", float), ("y", float)])
    assert write_csv(tmp_path / "e.csv", result).read_bytes() == b'"time","y"\r\n'
