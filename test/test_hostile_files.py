"""
Hostile survey files, output paths and measured values: one line, exit 2, before the work.

Every case runs through ``cli.main`` in a child under a 2 GiB address-space cap
(``capped_cli``): a chainage step of a nanometre would make the uniform resampling allocate
terabytes, a 1.5 MB header line gigabytes once held as text. Each survey file goes through
every command that reads one (``track-psd``, ``psd``/``simulate``/``analyze --track-file``)
and ``track_server``; each output option is pointed at a device, a link to one, a FIFO and a
folder, which must still be what they were afterwards.
"""

from __future__ import annotations

import contextlib
import io
import os
import pathlib
import stat

import numpy as np
import pytest
import yaml

from capped_cli import run_capped, run_process_capped
from ride_vibration.bounded_file import open_bounded_text
from ride_vibration.cli import main
from ride_vibration.errors import LimitError, RideVibrationError
from ride_vibration.limits import INPUT_LINE_BYTES, Limit, too_long
from ride_vibration.output_file import atomic_output, write_output_text
from ride_vibration.processes import python_module

HEADER = 'chainage_m,eta_m\n'
#: More bytes than one line may hold (INPUT_LINE_BYTES is 1e6).
LONG = 1_500_000


def _rows(x) -> str:
    return ''.join(f'{float(v)!r},{1e-3 * np.sin(v):.6g}\n' for v in x)


def _fine(step: float) -> str:
    """1000 samples `step` apart, then 100 m at 0.25 m: the median spacing is `step`."""
    x = np.r_[np.arange(1000) * step, 1e-3 + np.arange(1, 401) * 0.25]
    return HEADER + _rows(x)


#: name -> (file text, what the one line must say; {file} is the file's path).
SURVEYS = {
    'step 1e-6 m': (_fine(1e-6), '{file}: resampling at its median spacing 1e-06 m asks for '
                                 '1e+08 survey grid samples; the limit is 2e+07'),
    'step 1e-9 m': (_fine(1e-9), 'asks for 1e+11 survey grid samples'),
    'step 1e-13 m': (_fine(1e-13), 'asks for 1e+15 survey grid samples'),
    'long header': ('chainage_m,eta_m,' + 'x' * LONG + '\n' + _rows(range(10)),
                    '{file}:1: more than 1e+06 bytes in one line of input; the limit is 1e+06'),
    'long row': (HEADER + _rows(range(10)) + '5,' + '1' * LONG + '\n' + _rows(range(11, 20)),
                 '{file}:12: more than 1e+06 bytes in one line'),
    'one line': ('x' * (3 * LONG), '{file}:1: more than'),
    'header only': (HEADER, '{file}: fewer than two data rows after the header (line 1)'),
    'comments only': (HEADER + '# nothing\n# yet\n', 'fewer than two data rows'),
    'km near 1e306': ('chainage_km,eta_m\n1e306,0.001\n1.0000001e306,0.002\n',
                      '{file}:2: chainage inf m is absurd (beyond ±1e+09 m)'),
    'm at 1e300': (HEADER + '0,0.001\n1e300,0.002\n', '{file}:3: chainage 1e+300 m is absurd'),
    'underscore': (HEADER + '0,0.001\n1,0.002\n1_000,0.001\n',
                   "{file}:4: not a number in column 1: '1_000'"),
    'other digits': (HEADER + '0,0.001\n1,0.002\n\uff13,0.001\n', '{file}:4: not a number'),
}


@pytest.fixture(scope='module')
def files(tmp_path_factory):
    """Write the surveys and a small measured bag; make odd output targets."""
    root = tmp_path_factory.mktemp('hostile')
    surveys = {}
    for n, (name, (text, _)) in enumerate(SURVEYS.items()):
        surveys[name] = root / f'survey{n}.csv'
        surveys[name].write_text(text, encoding='utf-8')
    bag = root / 'bag'
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(['simulate', '--speed-kmh', '160', '--duration', '20', '--measured',
                     '--out', str(bag)]) == 0
    (root / 'folder.png').mkdir()
    os.mkfifo(root / 'fifo.png')
    os.symlink('/dev/full', root / 'device.png')
    targets = ['/dev/full', str(root / 'device.png'), str(root / 'fifo.png'),
               str(root / 'folder.png')]
    return {'root': root, 'surveys': surveys, 'bag': str(bag), 'targets': targets}


def _readers(path: str, bag: str, out: str) -> list[list[str]]:
    """Every command line that reads the survey ``path``."""
    return [['track-psd', path], ['psd', '--speed-kmh', '100', '--track-file', path],
            ['simulate', '--speed-kmh', '100', '--duration', '2', '--track-file', path,
             '--out', out],
            ['analyze', bag, '--track-file', path, '--out', out]]


@pytest.mark.slow  # 12 s in a loaded 2-core run
def test_every_reader_of_a_survey_answers_in_one_line_under_the_memory_cap(files):
    cases, expected = [], []
    for n, (name, (_, message)) in enumerate(SURVEYS.items()):
        path = str(files['surveys'][name])
        for argv in _readers(path, files['bag'], str(files['root'] / f'out{n}')):
            cases.append(argv)
            expected.append(message.format(file=path))
    for outcome, message in zip(run_capped(cases), expected):
        line = outcome.one_line_refusal()
        assert message in line, (outcome.argv, line)
    assert not any(files['root'].glob('out*')), 'output written for a refused survey'


@pytest.mark.slow  # 9 s in a loaded 2-core run
def test_the_comfort_record_reader_too(files):
    root = files['root']
    (root / 'only_header.csv').write_text('t,a\n')
    (root / 'only_a.csv').write_text('a\n')
    (root / 'long.csv').write_text('t,a\n0,1\n' + '1,' + '2' * LONG + '\n')
    outcomes = run_capped([['comfort', '--input', str(root / name), '--fs', '200']
                           for name in ('only_header.csv', 'only_a.csv', 'long.csv')])
    lines = [o.one_line_refusal() for o in outcomes]
    assert 'fewer than two samples' in lines[0]
    assert 'shorter than one Cc_z window' in lines[1]
    assert f'{root / "long.csv"}:3: more than 1e+06 bytes in one line' in lines[2]


@pytest.mark.parametrize('survey', ['step 1e-9 m', 'long header', 'underscore'])
def test_track_server_answers_in_one_line_under_the_memory_cap(files, ros_env, survey):
    path = str(files['surveys'][survey])
    proc = run_process_capped(python_module('ride_vibration.ros.track_server', '--ros-args',
                                            '-p', f'track_file:={path}'), ros_env, 60)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr[-2000:]
    assert lines[0].startswith('track_server: error: ')
    assert SURVEYS[survey][1].format(file=path) in lines[0], lines[0]


def _modes(root: pathlib.Path, name: str, frequency, uncertainty=None) -> str:
    entry = {'name': 'first bending', 'frequency_hz': frequency}
    if uncertainty is not None:
        entry['uncertainty_hz'] = uncertainty
    path = root / f'{name}.yaml'
    path.write_text(yaml.safe_dump({'modes': [entry, {'name': 'bounce',
                                                      'frequency_hz': 1.17}]}))
    return str(path)


@pytest.mark.slow  # 17 s in a loaded 2-core run
def test_output_paths_that_are_no_regular_file_are_refused_and_left_alone(files):
    root, bag = files['root'], files['bag']
    modes = _modes(root, 'modes', 8.2)
    survey, record = root / 'good.csv', root / 'record.csv'
    x = np.arange(0.0, 3000.0, 0.25)
    np.savetxt(survey, np.c_[x, 1e-3 * np.sin(x / 5.0)], delimiter=',',
               header='chainage_m,eta_m', comments='', fmt='%.6g')
    np.savetxt(record, 0.1 * np.sin(np.arange(0, 12, 1 / 200)), header='a', comments='')
    writers = [['calibrate', '--modes', modes, '--fit', 'EI', '--write-config', '{target}'],
               ['identify', bag, '--write-config', '{target}'],
               ['identify', bag, '--plot', '{target}'],
               ['comfort', '--input', str(record), '--fs', '200', '--plot', '{target}'],
               ['weighting', '--filter', 'wb-en12299', '--fs', '200', '--plot', '{target}'],
               ['response', '--speed-kmh', '100', '--plot', '{target}'],
               ['psd', '--speed-kmh', '100', '--plot', '{target}'],
               ['track-psd', str(survey), '--plot', '{target}'],
               ['optimize-damping', '--speeds-kmh', '100', '--plot', '{target}']]
    before = {t: stat.S_IFMT(os.stat(t).st_mode) for t in files['targets']}
    cases = [[a.format(target=t) for a in argv] for argv in writers for t in files['targets']
             if not (t == '/dev/full' and '--plot' in argv)]   # --plot must end in .png
    for outcome in run_capped(cases):
        line = outcome.one_line_refusal()
        assert 'exists and is not a regular file (not replaced)' in line, line
    assert {t: stat.S_IFMT(os.stat(t).st_mode) for t in files['targets']} == before
    assert not [p.name for p in root.iterdir() if p.name.startswith('.')]  # no temp left


@pytest.mark.slow  # 25 s in a loaded 2-core run
def test_a_file_in_an_out_folder_is_no_exception(files):
    out = files['root'] / 'analysis'
    out.mkdir()
    os.mkfifo(out / 'summary.json')
    outcome, = run_capped([['analyze', files['bag'], '--out', str(out)]])
    line = outcome.one_line_refusal()
    assert f'{out / "summary.json"}: exists and is not a regular file' in line, line
    assert stat.S_ISFIFO(os.stat(out / 'summary.json').st_mode)


def test_output_is_atomic_beside_the_target(tmp_path):
    target = tmp_path / 'config.yaml'
    target.write_text('old\n')
    os.chmod(target, 0o640)
    with pytest.raises(RuntimeError):
        with atomic_output(target) as tmp:
            pathlib.Path(tmp).write_text('half')
            assert pathlib.Path(tmp).parent == tmp_path        # same folder: os.replace
            raise RuntimeError('the writer fails')
    assert target.read_text() == 'old\n' and sorted(tmp_path.iterdir()) == [target]
    link = tmp_path / 'link.yaml'
    link.symlink_to(target)
    write_output_text(link, 'new\n')
    assert link.is_symlink() and target.read_text() == 'new\n'    # the link kept
    assert stat.S_IMODE(os.stat(target).st_mode) == 0o640          # and the file's mode
    with pytest.raises(RideVibrationError, match='is not a folder'):
        write_output_text(tmp_path / 'missing' / 'x.yaml', '')


@pytest.mark.parametrize('frequency, uncertainty, message', [
    (1e-300, None, 'frequency_hz 1e-300 is outside 0.01-1000 Hz'),
    (1e300, None, 'frequency_hz 1e+300 is outside 0.01-1000 Hz'),
    (1e-3, None, 'frequency_hz 0.001 is outside'),
    (5000.0, None, 'frequency_hz 5000 is outside'),
    (8.2, 1e-300, 'uncertainty_hz 1e-300 is outside 1e-06-1 times the frequency (8.2 Hz)'),
    (8.2, 1e300, 'uncertainty_hz 1e+300 is outside'),
])
def test_modal_frequencies_are_bounded_to_a_physical_range(tmp_path, capsys, frequency,
                                                           uncertainty, message):
    modes = _modes(tmp_path, 'modes', frequency, uncertainty)
    assert main(['calibrate', '--modes', modes]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and message in err, err


@pytest.mark.parametrize('band, message', [
    (['--fmin', '5', '--fmax', '5.0001'], 'the band 5-5.0001 Hz is narrower than 8 steps of '
                                          'the 0.0244 Hz resolution of 40.96-s segments'),
    (['--fmin', '5', '--fmax', '5.1'], 'narrower than 8 steps'),
    (['--fmin', '1', '--fmax', '1.5', '--segment', '10'], 'resolution of 10-s segments'),
])
def test_identify_refuses_a_band_narrower_than_the_resolution(files, capsys, band, message):
    assert main(['identify', files['bag'], *band]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and message in err, err


def _lines_read(path, text: str, max_line: int, chunk: int) -> list[str]:
    path.write_text(text)
    limit = Limit(INPUT_LINE_BYTES.name, max_line, 'a test')
    with open_bounded_text(path, 10 ** 9, max_line=max_line, too_long=too_long(limit, 'f')) as f:
        out = []
        while True:
            part = f.read(chunk)
            if not part:
                return out
            out.append(part)


@pytest.mark.parametrize('chunk', [1, 7, 4096, 10 ** 7])
def test_the_line_limit_is_exact_whatever_the_reads(tmp_path, chunk):
    # Lines of exactly the limit pass (its newline not counted); one byte more is refused,
    # at its line number, wherever the reads cut the file.
    ok = 'a' * 50 + '\n' + 'b' * 50 + '\n' + 'c' * 50
    assert ''.join(_lines_read(tmp_path / 'ok', ok, 50, chunk)) == ok
    for text, line in (('a' * 51 + '\n', 1), ('a\n' * 3 + 'b' * 51 + '\nc\n', 4),
                       ('a\n' + 'b' * 51, 2)):
        with pytest.raises(LimitError, match=f'^f:{line}: more than 50 bytes'):
            _lines_read(tmp_path / 'long', text, 50, chunk)
