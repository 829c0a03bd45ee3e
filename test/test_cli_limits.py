"""
Requests that would exhaust memory or time are refused up front, naming the limit.

Each limit of ``limits.py`` is hit by a request that would need far more than the
machine has; the refusal must come in one line that names the options, the amount and the
limit, and must come before the work: the memory Python allocates during the call is
measured (tracemalloc) and must stay small. Also: strict JSON on stdout, warnings and
internal errors in one line, and the table of limits in docs/command-line.md matching the code's.
"""

from __future__ import annotations

import json
import math
import pathlib
import tracemalloc
import warnings

import numpy as np
import pytest

from ride_vibration import strict_json
from ride_vibration.cli import TRACEBACK_ENV, build_parser, main
from ride_vibration.cli import modes as modes_command
from ride_vibration.cli.simulate import demands as simulate_demands
from ride_vibration.errors import LimitError, RideVibrationError
from ride_vibration.limits import (BAG_MESSAGES, DAMPING_MAP, FREQUENCIES, INPUT_BYTES, LIMITS,
                                   LIVE_SECONDS, LOCAL_WORKERS, MODEL_STEPS, PROFILE_SAMPLES,
                                   SECTIONS, SPEEDS, require)

LIMITS_DOC = pathlib.Path(__file__).resolve().parents[1] / 'docs' / 'command-line.md'
#: Bytes Python may allocate while refusing a request (the parser and its modules are built
#: once before the measurement; a refused request allocates next to nothing).
REFUSAL_BYTES = 5e6


def _refused(capsys, argv):
    """Run ``argv``; return (stderr line, peak bytes allocated) of its refusal."""
    main(['modes', '--json'])  # imports and first-use caches, outside the measurement
    capsys.readouterr()
    tracemalloc.start()
    try:
        try:
            code = main(argv)
        except SystemExit as exc:  # refused by the parser
            code = exc.code
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    err = capsys.readouterr().err
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and 'Traceback' not in err, err
    return err.strip(), peak


@pytest.mark.parametrize('limit, argv', [
    (MODEL_STEPS, ['simulate', '--speed-kmh', '100', '--duration', '1e9', '--out', '{out}']),
    (PROFILE_SAMPLES, ['simulate', '--speed-kmh', '300', '--duration', '1e6',
                       '--model-rate', '20', '--output-rate', '20', '--out', '{out}']),
    (BAG_MESSAGES, ['simulate', '--speed-kmh', '100', '--duration', '3600',
                    '--speed-rate', '1e5', '--out', '{out}']),
    (FREQUENCIES, ['response', '--speed-kmh', '100', '--df', '1e-6']),
    (FREQUENCIES, ['psd', '--speed-kmh', '100', '--fmin', '0.001', '--fmax', '1e5',
                   '--df', '1e-3']),
    (SPEEDS, ['optimize-damping', '--speeds-kmh', '80:999:0.000001']),
    (DAMPING_MAP, ['optimize-damping', '--speeds-kmh', '80:300:1', '--zeta-b-range', '0:1']),
    (LIVE_SECONDS, ['demo', '--duration', '1e9']),
    (LOCAL_WORKERS, ['fleet', 'no_bag', '--out', '{out}', '--workers', '1000']),  # parser: 1e4
])
def test_a_request_above_a_limit_is_refused_before_the_work(capsys, tmp_path, limit, argv):
    out = tmp_path / 'bag'
    line, peak = _refused(capsys, [a.format(out=out) for a in argv])
    assert limit.name in line and f'the limit is {limit.maximum:.3g}' in line, line
    assert peak < REFUSAL_BYTES, f'{peak / 1e6:.1f} MB allocated before refusing'
    assert not out.exists()  # nothing created


def test_sections_of_a_survey_above_the_limit_are_refused(capsys, tmp_path):
    survey = tmp_path / 'survey.csv'
    x = np.arange(0.0, 3000.0, 0.25)
    np.savetxt(survey, np.c_[x, 1e-3 * np.sin(x / 5.0)], delimiter=',',
               header='chainage_m,eta_m', comments='', fmt='%.6g')
    line, _ = _refused(capsys, ['track-psd', str(survey), '--section-m', '1e-3'])
    assert SECTIONS.name in line and '3e+06' in line, line


def test_an_input_file_above_the_limit_is_refused_unread(capsys, tmp_path):
    big = tmp_path / 'big.csv'
    with open(big, 'wb') as f:  # sparse: no disk used
        f.truncate(int(INPUT_BYTES.maximum) + 1)
    line, peak = _refused(capsys, ['comfort', '--input', str(big), '--fs', '200'])
    assert INPUT_BYTES.name in line and str(big) in line
    assert peak < REFUSAL_BYTES


@pytest.mark.parametrize('argv, message', [
    # The examples refused at the parser, by the bound of the option's kind.
    (['simulate', '--speed-kmh', '100', '--duration', '10', '--model-rate', '1e6',
      '--output-rate', '10', '--out', 'x'], 'argument --model-rate: must be within 20-100000 Hz'),
    (['optimize-damping', '--speeds-kmh', '80:1e9:1'], 'must be within 1-1000 km/h'),
    (['weighting', '--filter', 'wb-en12299', '--fs', '1e300'], 'must be within 20-100000 Hz'),
    (['response', '--speed-kmh', '100', '--fmax', '1e300'], 'must be within 0.001-100000 Hz'),
    (['response', '--speed-kmh', '100', '--df', '100'], 'leaves one frequency'),
])
def test_hopeless_values_are_refused_in_one_line(capsys, argv, message):
    line, _ = _refused(capsys, argv)
    assert message in line, line


def test_limits_refuse_nan_and_infinity_and_accept_the_maximum():
    require(MODEL_STEPS, MODEL_STEPS.maximum, 'x')
    for amount in (math.nan, math.inf, MODEL_STEPS.maximum * (1 + 1e-12)):
        with pytest.raises(LimitError, match='the limit is 1e\\+08'):
            require(MODEL_STEPS, amount, 'x')


def test_simulate_demands_count_what_the_session_holds(tmp_path, capsys):
    # 10 s at 1000 Hz = 1e4 steps: a session of that size goes through and writes its bag.
    bag = tmp_path / 'bag'
    assert main(['simulate', '--speed-kmh', '100', '--duration', '10', '--out', str(bag),
                 '--json']) == 0
    written = json.loads(capsys.readouterr().out)
    args = build_parser().parse_args(['simulate', '--speed-kmh', '100', '--duration', '10',
                                      '--out', 'x'])
    amounts = {d.limit.name: d.amount for d in simulate_demands(args)}
    assert amounts[MODEL_STEPS.name] == 10 * 1000
    # The estimate bounds what was written, within 10 % (comfort and diagnostics once a
    # second from the first complete window: 9 in 10 s, counted as 10).
    messages = sum(written['messages'].values())
    assert messages <= amounts[BAG_MESSAGES.name] <= 1.1 * messages


def test_the_docs_list_every_limit():
    rows = {line.split('|')[1].strip(): line.split('|')[2].strip()
            for line in LIMITS_DOC.read_text().splitlines() if line.count('|') >= 5}
    for limit in LIMITS:
        expected = '2 × CPUs' if limit is LOCAL_WORKERS else f'{limit.maximum:.3g}'
        assert rows.get(limit.name) == expected, limit.name


def test_strict_json_writes_null_for_non_finite():
    text = strict_json.dumps({'a': math.nan, 'b': np.array([1.0, np.inf]), 'c': np.float32(2),
                              'd': (-math.inf,)}, indent=None)
    assert json.loads(text) == {'a': None, 'b': [1.0, None], 'c': 2.0, 'd': [None]}


def _strict(text: str):
    def refuse(name):
        raise AssertionError(f'{name} in JSON output')
    return json.loads(text, parse_constant=refuse)


def test_weighting_json_above_nyquist_is_null(capsys):
    assert main(['weighting', '--filter', 'wb-en12299', '--fs', '20', '--freqs', '1,15',
                 '--json']) == 0
    data = _strict(capsys.readouterr().out)
    assert data['digital']['magnitude'][1] is None and data['digital']['magnitude'][0] > 0


def test_comfort_json_of_a_short_record_is_strict(capsys, tmp_path):
    # 12 s: no complete 5-minute block, a partial N_MV; whatever is undefined is null.
    record = tmp_path / 'a.csv'
    a = 0.1 * np.sin(2 * np.pi * 2.0 * np.arange(0, 12, 1 / 200))
    np.savetxt(record, a, header='a', comments='', fmt='%.6g')
    assert main(['comfort', '--input', str(record), '--fs', '200', '--json']) == 0
    _strict(capsys.readouterr().out)


def test_a_warning_is_one_line(capsys, monkeypatch):
    def run(args):
        with np.errstate(divide='warn'):
            np.log(np.zeros(1))  # numpy's RuntimeWarning, through the warnings module
        warnings.warn('second\nline', UserWarning)
        return 0
    monkeypatch.setattr(modes_command, 'run', run)
    assert main(['modes']) == 0
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 2 and all(line.startswith('ride-vibration modes: warning: ')
                                   for line in lines), lines
    assert 'divide by zero' in lines[0] and lines[1].endswith('second | line')


def test_a_refused_command_ends_with_its_error_line_alone(capsys, monkeypatch):
    # An overflow on the way to a value the command then refuses is that error's symptom.
    def run(args):
        with np.errstate(over='warn'):
            np.float64(1e308) * 10.0
        raise RideVibrationError('refused')
    monkeypatch.setattr(modes_command, 'run', run)
    assert main(['modes']) == 2
    assert capsys.readouterr().err == 'ride-vibration modes: error: refused\n'


def test_an_internal_error_is_one_line_exit_1(capsys, monkeypatch):
    monkeypatch.setattr(modes_command, 'run', lambda args: 1 / 0)
    monkeypatch.delenv(TRACEBACK_ENV, raising=False)
    assert main(['modes']) == 1
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'internal error: ZeroDivisionError' in err, err
    monkeypatch.setenv(TRACEBACK_ENV, '1')
    with pytest.raises(ZeroDivisionError):
        main(['modes'])


def test_a_parser_report_over_lines_is_one_line(capsys, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('geometry:\n  L: {value: [1,\n  unclosed\n')
    assert main(['modes', '--config', str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and str(bad) in err, err
