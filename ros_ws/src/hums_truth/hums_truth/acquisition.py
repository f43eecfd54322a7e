"""The single run's length: how many rotor revolutions one acquisition lasts.

A single run (docs/method.md section 4) starts at a tacho pulse and lasts t_p revolutions; its
verdict is the decision of its last revolution (E10, E11). The paper's runs are 5 revolutions,
the default of its cases; a longer acquisition (e.g. 50 revolutions: study case 10) is a
parameter of every command, cell and node that flies or decides runs. Read from here, never
typed again. No imports: `hums --help` and the nodes' parameter modules read it at once.
"""

DEFAULT_RUN_REVS = 5     # the paper's single run: t_p = 5 revolutions, decision on the 5th
MAX_RUN_REVS = 100       # the longest run any command or node accepts (1..MAX_RUN_REVS)


def check_run_revs(revs, what: str = 'revs') -> int:
    """revs as an int in 1..MAX_RUN_REVS; else ValueError naming `what`."""
    if isinstance(revs, (bool, float)) or not hasattr(revs, '__index__'):
        raise ValueError(f'{what} = {revs!r}: a whole number of revolutions 1..{MAX_RUN_REVS}')
    revs = int(revs)
    if not 1 <= revs <= MAX_RUN_REVS:
        raise ValueError(f'{what} = {revs}: a single run lasts 1..{MAX_RUN_REVS} revolutions')
    return revs
