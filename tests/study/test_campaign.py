"""hums campaign (issue 31 items 3-5), a short one: the demo aircraft's flights with the pitch
link growing linearly, each flight's severity (E21-E23) and the trend (E24-E26) with its plot;
the true severity lies in most flights' 90 % intervals and the trend's level follows it."""

import numpy as np

from hums_mmae.study.campaign import Campaigns, CampaignSpec, campaign_stats, plot_campaign


def test_short_campaign(tmp_path):
    spec = CampaignSpec(fault='pitch_link', onset_h=0.0, limit_hours=40.0, flight_hours=4.0,
                        runs_per_flight=1)
    c = Campaigns()
    r = c.fly(spec, seed=3)
    e = r['faults']['pitch_link']
    assert len(e['estimates']) == len(r['hours']) == 10
    true = np.asarray(e['true_change'])
    lo = np.array([x['low'] for x in e['estimates']])
    hi = np.array([x['high'] for x in e['estimates']])
    assert np.mean((lo <= true) & (true <= hi)) >= 0.6
    level = np.array([s['level'] for s in e['trend']])
    assert abs(level[-1] - true[-1]) < 0.3 * c.limits['pitch_link']
    assert e['trend'][-1]['rate'] > 0
    plot_campaign(r, 'pitch_link', tmp_path / 'c.png')
    assert (tmp_path / 'c.png').stat().st_size > 10_000
    stats = campaign_stats([r], 'pitch_link')
    assert stats['campaigns'] == 1 and stats['in_time'] in (0, 1)
