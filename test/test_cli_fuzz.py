"""
Every subcommand over a table of bad arguments: exit 2, one line on stderr, no traceback.

The subcommands and their options are read from the CLI's own parser (``build_parser``), so
a subcommand added later is fuzzed as soon as it is registered. Each option gets the bad
values of its kind (read from its argparse action: type, choices, metavar), on top of good
values for the subcommand's required arguments, so that the bad value is what is refused.
Cases run in-process (``cli.main``) under a wall-clock alarm; a sample runs as real
``python -m ride_vibration`` processes. A case fails on any exit code but 2, more or less
than one line on stderr, a traceback or internal error, or an alarm.

A value that is legitimately accepted for one option (``--seed 0``) is listed in
``ACCEPTED`` with the reason; every other pairing must be refused.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from ride_vibration.cli import build_parser, main

#: Seconds one in-process case may take (the machine is shared: generous, but a command that
#: would run out of memory or time is refused in well under a second).
CASE_LIMIT_S = 20
#: Seconds the process sample may take, all together (mostly imports, ~2 s of CPU each).
PROCESS_LIMIT_S = 90

#: Bad values per option kind. Numbers: not numbers, not finite, far out of any range.
NUMBER = ('abc', '', 'nan', 'inf', '-inf', '1e400', '1e300', '-1e300', '1e-300')
INTEGER = ('abc', '1.5', '-1', '1e400', '9' * 5000)
CHOICE = ('no-such-choice',)
#: Input paths: placeholders filled in by the ``files`` fixture.
INPUT = ('{missing}', '{directory}', '{fifo}', '{binary}', '{empty}', '{fine_survey}',
         '{long_line}', '{header_only}', '{absurd_modes}')
#: Output paths: in no folder, or an existing device (a link to one) or FIFO.
OUTPUT = ('{under_a_file}', '/dev/full', '{device}', '{fifo}')
BY_TYPE = {
    'speed_range': ('80:1e9:1', '80:70:1', '80:100:0', '1e300', 'nan', ':', '80,abc'),
    'ratio_range': ('0:20', '1:0', 'nan:1', 'abc', '0:inf'),
    'float_list': ('1,nan', '1,1e300', ',', 'abc', '1,-1'),
    'per_bogie': ('0.1,20', 'nan', '1,2,3', '-1'),
    'metadata_key': ('', ' ', 'a\nb', 'k' * 300),
    'line_name': ('', ' ', 'a\nb', 'n' * 300),
    'scheduler_address': ('', ' '),
}
BY_METAVAR = {'FILE.png': ('{under_a_file}.png', 'plot.jpg', '{device}.png', '{fifo}.png'),
              'LO,HI|D1': ('D9', '5,1', 'nan,1', 'abc')}
#: (command, option, value) pairs that are valid, with the reason.
ACCEPTED: dict[tuple[str, str, str], str] = {
    ('analyze', '--segment-s', '1e300'): 'a Welch segment longer than the record is the record',
    ('analyze', '--segment-s', '1e-300'): 'rounded up to the shortest segment (nperseg said)',
    **{('simulate', option, '1e-300'): 'a sensor without noise or bias is a valid what-if'
       for option in ('--imu-noise', '--imu-bias')},
    **{('track-psd', option, '1e300'): 'longer than the survey is the whole survey'
       for option in ('--section-m', '--segment-m', '--max-gap')},
    ('track-psd', '--band-m', ''): 'an empty band is no band given (detected)',
}
#: Commands whose every run-level case (one the parser accepts) costs seconds: run them with
#: RIDE_VIBRATION_FUZZ_COSTLY=1 (the parser-level cases always run).
#: (fleet checks its inputs before it starts a cluster: its cases run by default, in ms.)
COSTLY = {'demo': 'starts the node, the recorder and telemetry_sim'}
#: Good values of required arguments, by (command, dest) or dest.
GOOD = {
    'speed_kmh': '120', 'duration': '2', 'filter': 'wb-en12299', 'input': '{record}',
    'speeds_kmh': '100', 'out': '{fresh}', 'bag': '{bag}', 'bags': '{bag}',
    'file': '{survey}', 'modes': '{modes}',
}
#: Options added to a command's base arguments (fleet: one local worker, not a cluster).
BASE_EXTRA = {'fleet': ['--workers', '1']}


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    actions = build_parser()._actions
    sub = next(a for a in actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _kind_values(action: argparse.Action) -> tuple[str, ...]:
    """Return the bad values for one option, from its kind."""
    if action.nargs == 0:
        return ()  # a flag
    if action.choices is not None:
        return CHOICE
    if action.metavar in BY_METAVAR:
        return BY_METAVAR[action.metavar]
    type_name = getattr(action.type, '__name__', '')
    if type_name in BY_TYPE:
        return BY_TYPE[type_name]
    if action.type is int or 'whole number' in type_name or 'int' in type_name:
        return INTEGER
    if action.type is not None:
        return NUMBER
    if action.dest in ('out', 'write_config'):
        return OUTPUT
    if (action.metavar or '').split('.')[0].split('|')[0] in ('FILE', 'BAG', 'DIR'):
        return INPUT
    return ('',)


def _base(command: str, parser: argparse.ArgumentParser) -> list[str]:
    """Return good values for the command's required arguments (one of a required group)."""
    argv: list[str] = [command]
    chosen = set()
    for group in parser._mutually_exclusive_groups:
        if group.required:
            chosen.add(group._group_actions[0].dest)
    for action in parser._actions:
        if not (action.required or action.dest in chosen):
            continue
        value = GOOD.get(f'{command}:{action.dest}', GOOD.get(action.dest, '{missing}'))
        argv += [value] if not action.option_strings else [action.option_strings[0], value]
    return argv + BASE_EXTRA.get(command, [])


def _cases() -> list:
    """Return a pytest.param per (command, option, bad value), marked where it is costly."""
    cases = []
    for command, parser in _subcommands().items():
        base = _base(command, parser)
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            name = action.option_strings[0] if action.option_strings else action.dest
            for value in _kind_values(action):
                if (command, name, value) in ACCEPTED:
                    continue
                if action.option_strings:
                    argv = _replace_option(base, name) + [name, value]
                else:
                    argv = [value if a == GOOD.get(action.dest) else a for a in base]
                marks = []
                if command in COSTLY and _parses(parser, argv[1:]):
                    marks = [pytest.mark.slow, pytest.mark.skipif(
                        not os.environ.get('RIDE_VIBRATION_FUZZ_COSTLY'),
                        reason=f'{command} {COSTLY[command]}')]
                cases.append(pytest.param(argv, id=f'{command} {name}={value[:20]!r}',
                                          marks=marks))
    return cases


def _parses(parser: argparse.ArgumentParser, argv: list[str]) -> bool:
    """Return whether the parser accepts ``argv`` (so that the case reaches the command)."""
    with contextlib.redirect_stderr(io.StringIO()):
        try:
            parser.parse_args(argv)
        except SystemExit:
            return False
    return True


def _replace_option(argv: list[str], name: str) -> list[str]:
    """Return ``argv`` without ``name`` and its value (the bad one replaces it)."""
    if name not in argv:
        return list(argv)
    i = argv.index(name)
    return argv[:i] + argv[i + 2:]


CASES = _cases()


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    """Paths the placeholders name: good inputs (a bag, a record, a survey) and bad ones."""
    root = tmp_path_factory.mktemp('fuzz')
    (root / 'a_directory').mkdir()
    os.mkfifo(root / 'a_fifo')
    (root / 'binary').write_bytes(np.random.default_rng(1).bytes(4096))
    (root / 'empty').write_text('')
    t = np.arange(0.0, 40.0, 0.005)
    record = root / 'record.csv'
    np.savetxt(record, np.c_[t, 0.2 * np.sin(2 * np.pi * 1.5 * t)], delimiter=',',
               header='t,a', comments='', fmt='%.6g')
    x = np.arange(0.0, 3000.0, 0.25)
    survey = root / 'survey.csv'
    np.savetxt(survey, np.c_[x, 1e-3 * np.sin(2 * np.pi * x / 30.0)], delimiter=',',
               header='chainage_m,eta_m', comments='', fmt='%.6g')
    modes = root / 'modes.yaml'
    modes.write_text('modes:\n  - {name: first_bending, frequency_hz: 8.2, '
                     'uncertainty_hz: 0.1}\n')
    # Surveys and modes whose values are the trouble: a nanometre chainage step (a grid of
    # 1e11 samples), a 2 MB line, no data rows, a mode at 1e-300 Hz.
    fine = root / 'fine.csv'
    fine_x = np.r_[np.arange(1000) * 1e-9, 1e-3 + np.arange(1, 401) * 0.25]
    np.savetxt(fine, np.c_[fine_x, np.zeros_like(fine_x)], delimiter=',',
               header='chainage_m,eta_m', comments='', fmt='%.12g')
    (root / 'long_line').write_text('chainage_m,eta_m,' + 'x' * 2_000_000 + '\n0,0\n1,0\n')
    (root / 'header_only').write_text('chainage_m,eta_m\n')
    (root / 'absurd_modes').write_text('modes:\n  - {name: first_bending, frequency_hz: '
                                       '1.0e-300}\n')
    for name in ('device', 'device.png'):
        os.symlink('/dev/full', root / name)
    os.mkfifo(root / 'a_fifo.png')
    bag = root / 'bag'
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(['simulate', '--speed-kmh', '160', '--duration', '40', '--out',
                     str(bag)]) == 0
    return {'missing': str(root / 'missing'), 'directory': str(root / 'a_directory'),
            'fifo': str(root / 'a_fifo'), 'binary': str(root / 'binary'),
            'empty': str(root / 'empty'), 'under_a_file': str(root / 'empty' / 'x'),
            'record': str(record), 'survey': str(survey), 'modes': str(modes),
            'fine_survey': str(fine), 'long_line': str(root / 'long_line'),
            'header_only': str(root / 'header_only'),
            'absurd_modes': str(root / 'absurd_modes'), 'device': str(root / 'device'),
            'bag': str(bag), 'root': root}


def _fill(argv: list[str], files: dict, case: str) -> list[str]:
    fresh = files['root'] / f'fresh_{abs(hash(case))}'
    return [a.format(fresh=fresh, **files) if '{' in a else a for a in argv]


class _Alarm(Exception):
    pass


def _alarm(signum, frame):
    raise _Alarm()


def _run_in_process(argv: list[str]) -> tuple[int, str, float]:
    """Return (exit code, stderr, seconds) of ``main(argv)`` under the case alarm."""
    err = io.StringIO()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(CASE_LIMIT_S)
    start = time.monotonic()
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as exc:  # argparse
                code = exc.code
    except _Alarm:
        code = f'no answer within {CASE_LIMIT_S} s'
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    return code, err.getvalue(), time.monotonic() - start


def _check(code, err: str) -> None:
    lines = err.strip().splitlines()
    assert code == 2, f'exit {code}, stderr: {err[-500:]!r}'
    assert len(lines) == 1, f'{len(lines)} lines on stderr: {err[-800:]!r}'
    assert 'Traceback' not in err and 'internal error' not in err, err


@pytest.mark.parametrize('argv', CASES)
def test_bad_argument_is_one_line_exit_2(argv, files):
    code, err, _ = _run_in_process(_fill(argv, files, ' '.join(argv)))
    _check(code, err)


def test_every_subcommand_is_fuzzed():
    # The table is built from the parser: every subcommand and every valued option has cases.
    commands = _subcommands()
    ids = [case.id for case in CASES]
    assert {i.split(' ', 1)[0] for i in ids} == set(commands)
    for command, parser in commands.items():
        options = {a.option_strings[0] if a.option_strings else a.dest
                   for a in parser._actions if a.nargs != 0 and a.dest != 'help'}
        covered = {i.split(' ', 1)[1].split('=')[0] for i in ids if i.startswith(f'{command} ')}
        assert options <= covered, (command, options - covered)


#: Cases also run as processes (python -m ride_vibration): the issue's examples.
PROCESS_SAMPLE = (
    ['simulate', '--speed-kmh', '100', '--duration', '1e9', '--out', '{fresh}'],
    ['optimize-damping', '--speeds-kmh', '80:1e9:1'],
)


@pytest.mark.slow  # 16 s in a loaded 2-core run
def test_sample_as_processes(files):
    env = {**os.environ, 'PYTHONWARNINGS': 'default'}  # a warning would show, as a 2nd line
    env.pop('RIDE_VIBRATION_TRACEBACK', None)
    start = time.monotonic()
    procs = [subprocess.Popen([sys.executable, '-m', 'ride_vibration',
                               *_fill(argv, files, f'process {n}')],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=env)
             for n, argv in enumerate(PROCESS_SAMPLE)]
    try:
        for argv, proc in zip(PROCESS_SAMPLE, procs):
            left = max(1.0, PROCESS_LIMIT_S - (time.monotonic() - start))
            _, err = proc.communicate(timeout=left)
            _check(proc.returncode, err)
            assert 'limit' in err or 'must be within' in err, (argv, err)
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
