"""The pictures: resolution, size and SVG text that stays text."""

import struct
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest

from delay_lqr_ros import plots
from delay_lqr_ros.core.simulation import SimulationResult

SVG = '{http://www.w3.org/2000/svg}'


def png_size(path):
    """Return (width, height) [px] and the resolution [dots per inch] of a PNG file."""
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n'
    width, height = struct.unpack('>II', data[16:24])
    at = data.index(b'pHYs')
    per_metre, _, unit = struct.unpack('>IIB', data[at + 4:at + 13])
    assert unit == 1
    return width, height, per_metre * 0.0254


def svg_texts(path):
    """Return the text of every <text> element of an SVG file."""
    root = ElementTree.parse(path).getroot()
    return [''.join(node.itertext()) for node in root.iter(f'{SVG}text')]


def peaks(drift_cm, stable=True):
    return {'drift_m': [drift_cm / 100, drift_cm / 200, drift_cm / 300],
            'accel_m_s2': [1.5, 2.0, 2.5], 'force_N': 4000.0 * drift_cm, 'stable': stable}


def history(scale):
    time = np.arange(4000) * 0.002
    wave = scale * np.sin(2 * np.pi * time)[:, None] * np.ones(3)
    return SimulationResult(time=time, drift=wave / 100, drift_velocity=wave, accel=wave,
                            command=wave[:, :1] * 1e3, applied=wave[:, :1] * 1e3,
                            ground=time * 0, stable=True)


def draw_all(tmp_path, suffix):
    delays = np.linspace(0, 0.01, 11)
    runs = [peaks(0.1 + x, stable=x < 0.0045) for x in delays]
    runs[6:] = [peaks(100.0, stable=False)] * 5
    return {
        'fig3': plots.plot_sweep(delays, runs, tmp_path / f'fig3{suffix}', matched=False,
                                 margin=0.0042, title='controller designed for 0 s delay'),
        'fig4': plots.plot_sweep(delays, [peaks(0.1)] * 11, tmp_path / f'fig4{suffix}',
                                 matched=True, references={'no control': peaks(1.4),
                                                           'DLQR': peaks(0.1)}),
        'fig5': plots.plot_histories([('no_control', 'no control', history(1.0)),
                                      ('dlqr', 'DLQR', history(0.3)),
                                      ('compensated', 'compensated, lambda = 0.2 s',
                                       history(0.4))], tmp_path / f'fig5{suffix}'),
        'map': plots.plot_stability_map(delays, delays, 0.9 + np.add.outer(delays, delays) * 10,
                                        delays + 0.004, tmp_path / f'map{suffix}'),
    }


def test_png_pictures_are_150_dpi_and_their_drawn_size(tmp_path):
    for name, path in draw_all(tmp_path, '.png').items():
        width, height, dpi = png_size(path)
        assert dpi == pytest.approx(plots.DPI, abs=0.5) and plots.DPI >= 150, name
        # At least 7 x 5 inches at that resolution (matplotlib's tight box trims nothing:
        # constrained layout fills the canvas).
        assert width >= 7 * 150 and height >= 5 * 150, (name, width, height)


def test_svg_pictures_keep_their_labels_as_text(tmp_path):
    pictures = draw_all(tmp_path, '.svg')
    texts = {name: svg_texts(path) for name, path in pictures.items()}
    assert 'peak interstory drift [cm]' in texts['fig3']
    assert 'peak control force [N]' in texts['fig4']
    assert 'stable delays (linear scale)' in texts['fig3']
    assert 'time [s]' in texts['fig5'] and 'control force [N]' in texts['fig5']
    assert 'actual delay [s]' in texts['map'] and 'design delay [s]' in texts['map']
    # The 8 s tick of Figure 5 (an episode of 4000 samples at 2 ms).
    assert '8' in texts['fig5']
    # lambda in the legend as on the axes, and no label broken into glyphs (mathtext).
    assert 'compensated, λ = 0.2 s' in texts['fig5']
    assert 'actual time delay λ [s]' in texts['fig3']
    assert 'peak absolute acceleration [cm/s²]' in texts['fig4']
