"""results.csv written by a forked child (cosim.results.row_writer): the same bytes as formatting
in the process, the file's true length at a sync, a child's write error raised in the
parent, and no child left behind."""
import os
import signal

import numpy as np
import pytest

from cosim.forked import can_fork
from cosim.results.row_writer import ForkedWriter, InlineWriter
from cosim.results.table import RESULT_DIGITS, Table

pytestmark = pytest.mark.skipif(not can_fork(), reason="the writer forks on Linux only")

N_COLUMNS = 7


def _rows(n, seed=0):
    rows = np.random.default_rng(seed).normal(0, 1e6, (n, N_COLUMNS))
    rows[0, :6] = [np.nan, np.inf, -np.inf, -0.0, 5e-324, 1e308]  # repr's hard cases
    return rows


def _write(kind, path, blocks, header=b"a,b\n", resume_at=None):
    """Write ``blocks`` through a ``kind`` writer; the lengths sync() reported."""
    if resume_at is None:
        file = open(path, "wb")
        file.write(header)
    else:
        file = open(path, "rb+")
        file.truncate(resume_at)
        file.seek(resume_at)
    writer = kind(file, N_COLUMNS)
    lengths = []
    for block in blocks:
        writer.write(block)
        lengths.append(writer.sync())
    writer.close(completed=True)
    return lengths


def test_the_child_writes_the_bytes_the_process_would(tmp_path):
    # blocks larger than the pipe, so the parent also waits for the child
    blocks = [_rows(5), _rows(30000, 1), _rows(1, 2)]
    forked, inline = tmp_path / "forked.csv", tmp_path / "inline.csv"
    lengths = _write(ForkedWriter, forked, blocks)
    assert lengths == _write(InlineWriter, inline, blocks)
    assert forked.read_bytes() == inline.read_bytes()
    assert lengths[-1] == forked.stat().st_size
    # and the same text as Result.save's results.csv, which reads back to 12 digits
    rows = np.vstack(blocks)
    table = Table(["a"] + [f"c{i}" for i in range(N_COLUMNS - 1)], ["s"] * N_COLUMNS, rows)
    table.to_csv(tmp_path / "table.csv", RESULT_DIGITS)
    assert (tmp_path / "table.csv").read_bytes().split(b"\n", 2)[2] == \
        forked.read_bytes().split(b"\n", 1)[1]
    back = Table.from_csv(tmp_path / "table.csv").rows
    _within_12_digits(back, rows)
    # the exact form (baseline.csv) reads back bit for bit
    table.to_csv(tmp_path / "exact.csv")
    assert np.array_equal(Table.from_csv(tmp_path / "exact.csv").rows, rows, equal_nan=True)


def _within_12_digits(back, rows):
    """%.12g: half a unit in the 12th significant digit; nan, inf and signed zeros kept."""
    finite = np.isfinite(rows)
    assert np.array_equal(np.isnan(back), np.isnan(rows))
    assert np.array_equal(back[~finite & ~np.isnan(rows)], rows[~finite & ~np.isnan(rows)])
    assert np.array_equal(np.signbit(back[rows == 0]), np.signbit(rows[rows == 0]))
    x, y = back[finite], rows[finite]
    normal = np.abs(y) >= np.finfo(float).tiny  # a subnormal keeps fewer digits itself
    assert np.all(np.abs(x - y)[normal] <= 5.001e-12 * np.abs(y)[normal])
    assert np.all(np.abs(x - y)[~normal] <= 5.001e-12 * np.finfo(float).tiny)


def test_a_resumed_file_continues_where_a_sync_left_it(tmp_path):
    path = tmp_path / "results.csv"
    first = _write(ForkedWriter, path, [_rows(10), _rows(10, 1)])
    _write(ForkedWriter, path, [_rows(10, 2)], resume_at=first[0])
    whole = tmp_path / "whole.csv"
    _write(InlineWriter, whole, [_rows(10), _rows(10, 2)])
    assert path.read_bytes() == whole.read_bytes()


def test_a_write_error_in_the_child_is_raised_in_the_parent_with_its_reason():
    writer = ForkedWriter(open("/dev/full", "wb"), N_COLUMNS)  # every write: ENOSPC
    pid = writer.pid
    writer.write(_rows(3))
    with pytest.raises(OSError, match="No space left on device"):
        writer.sync()
    writer.close(completed=False)
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, 0)  # reaped


def test_ctrl_c_is_the_parents_and_an_unfinished_file_stops_the_child(tmp_path):
    path = tmp_path / "results.csv"
    file = open(path, "wb")
    writer = ForkedWriter(file, N_COLUMNS)
    os.kill(writer.pid, signal.SIGINT)  # what the terminal sends the whole group
    writer.write(_rows(4))
    assert writer.sync() == path.stat().st_size > 0  # the child ignored it
    writer.write(_rows(20000))
    pid = writer.pid
    writer.close(completed=False)  # does not wait for those rows
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, 0)
