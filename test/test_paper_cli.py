"""The ``paper`` and ``optimize-damping`` commands end to end."""

import json

import pytest

from ride_vibration.cli import main


@pytest.mark.slow
def test_paper_writes_figures_and_page(tmp_path, capsys):
    assert main(['paper', '--out', str(tmp_path)]) == 0
    pngs = sorted(p.name for p in tmp_path.glob('*.png'))
    assert len(pngs) == 5 and all((tmp_path / p).read_bytes()[:4] == b'\x89PNG' for p in pngs)
    page = (tmp_path / 'findings.md').read_text()
    assert '8 of 8 findings reproduced' in page
    assert page.count('| symmetric |') == 5 and page.count('| antisymmetric |') == 5
    assert all(f'({p})' in page for p in pngs)
    assert '[yes]' in capsys.readouterr().out


@pytest.mark.slow  # 6 s in a loaded 2-core run
def test_optimize_damping_json_and_plot(tmp_path, capsys):
    plot = tmp_path / 'map.png'
    assert main(['optimize-damping', '--speeds-kmh', '100:200:50', '--point', 'all',
                 '--objective', 'n_mv_z', '--json', '--plot', str(plot)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [o['speed_kmh'] for o in out['optima']] == pytest.approx([100, 150, 200])
    assert all(0.02 < o['zeta_c'] < 0.8 and o['interior'] for o in out['optima'])
    assert out['held_zeta_b'] == pytest.approx(0.22) and plot.read_bytes()[:4] == b'\x89PNG'


@pytest.mark.parametrize('argv', [['--speeds-kmh', '200:100:10'],
                                  ['--speeds-kmh', '100', '--zeta-c-range', '0.5:0.1'],
                                  ['--speeds-kmh', '100', '--plot', 'map.svg'],
                                  ['--speeds-kmh', '100', '--fmin', '20', '--fmax', '5']])
def test_optimize_damping_rejects_bad_input(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        code = main(['optimize-damping', *argv])
        raise SystemExit(code)
    assert exit_info.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
