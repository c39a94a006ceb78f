"""RefusalLog: counts per kind, the last reason, bounded text, thread safety."""
import threading

from og_planner.ros.refusals import MAX_REASON_CHARS, RefusalLog


def test_counts_and_last_reason():
    log = RefusalLog(('parameters', 'requests'))
    assert log.values() == {'refused parameters': '0', 'refused requests': '0',
                            'last refusal': ''}
    log.record('parameters', 'horizon = 0: must be >= 1')
    log.record('goals', 'no plan')
    assert log.count('parameters') == 1 and log.count('goals') == 1 and log.count() == 2
    assert log.last == 'goals: no plan'
    assert log.values()['refused goals'] == '1'


def test_reason_is_bounded_and_one_line():
    log = RefusalLog()
    log.record('requests', 'initial_guess = [' + ', '.join(['1.0'] * 10**5) + ']\nsecond line')
    reason = log.last.split(': ', 1)[1]
    assert len(reason) <= MAX_REASON_CHARS and '\n' not in reason and reason.endswith('...')


def test_concurrent_records_are_all_counted():
    log = RefusalLog()
    threads = [threading.Thread(target=lambda: [log.record('requests', 'x') for _ in range(500)])
               for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert log.count('requests') == 2000
