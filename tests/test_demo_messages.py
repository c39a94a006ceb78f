"""What og-demo tells its user (issue 9).

The top-level report's planning time and the message after Ctrl-C.

* A run through the ROS graph is planned by the planner node: its report (made from the
  bag) has no planning wall time, and the top-level report said "planning nan s" for every
  scenario. It now gives the plans' solve times.
* Ctrl-C before the recorder started said "what was recorded is in runs/…" where no bag
  exists; it now says that nothing was recorded, and names the bag(s) otherwise.
"""
import signal

import pytest

from og_planner.demo import cli as demo
from og_planner.report.markdown import top_level_markdown
from og_planner.report.experiments import offline_record
from og_planner.report.summary import summarize


@pytest.fixture(scope='module')
def graph_like_summary():
    """Return a summary as og-demo's report from a bag has it: no planning wall time."""
    record = offline_record('paper_range_squared', runs=2, execution_seed=None)
    record.timing.pop('planning')
    return summarize(record)


def _reports_section(markdown: str) -> str:
    return markdown.split('## Reports', 1)[1]


def test_top_level_report_gives_solve_times_of_a_graph_run(graph_like_summary):
    s = graph_like_summary
    text = _reports_section(top_level_markdown([('paper_range_squared', s)], 2, 'intro'))
    assert 'nan' not in text, text
    total = sum(p['solve_time'] for p in s['plans'])
    assert f'planner node solve time {total:.3f} s' in text, text


def test_top_level_report_gives_planning_wall_time_offline(graph_like_summary):
    s = {**graph_like_summary, 'timing': {**graph_like_summary['timing'], 'planning': 1.25}}
    text = _reports_section(top_level_markdown([('paper_range_squared', s)], 2, 'intro'))
    assert '(planning 1.25 s, Monte Carlo' in text, text


@pytest.fixture
def restore_signals():
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    yield
    for sig, handler in saved.items():
        signal.signal(sig, handler)


@pytest.mark.parametrize('bag_started', [False, True])
def test_interrupt_message_says_what_was_recorded(bag_started, tmp_path, monkeypatch, capsys,
                                                  restore_signals):
    def interrupted(scenario, out_dir, *args, **kwargs):
        if bag_started:
            (out_dir / 'bag').mkdir()
        raise KeyboardInterrupt

    monkeypatch.setattr(demo, 'run_scenario', interrupted)
    assert demo.main(['--out', str(tmp_path)]) == 130
    err = capsys.readouterr().err
    assert 'og-demo: interrupted; nodes stopped' in err
    bags = list(tmp_path.glob('*/paper_range_squared/bag'))
    if bag_started:
        assert len(bags) == 1 and f'what was recorded is in {bags[0]}' in err, err
    else:
        assert not bags and 'what was recorded' not in err, err
        assert 'nothing was recorded' in err, err


@pytest.mark.parametrize('argv, mode, warned', [
    ([], 'none', False), (['--replan', 'none'], 'none', False),
    (['--replan', 'off'], 'none', True), (['--replan', 'deviation'], 'deviation', False)])
def test_replan_choices(argv, mode, warned, tmp_path, monkeypatch, capsys, restore_signals):
    """``--replan none`` (the default); ``off`` is its deprecated spelling, warned about."""
    seen = []

    def stop(scenario, out_dir, *args, replan, **kwargs):
        seen.append(replan)
        raise KeyboardInterrupt

    monkeypatch.setattr(demo, 'run_scenario', stop)
    assert demo.main(['--out', str(tmp_path), *argv]) == 130
    err = capsys.readouterr().err
    assert seen == [mode]
    assert ('--replan off is deprecated, use --replan none' in err) == warned, err
