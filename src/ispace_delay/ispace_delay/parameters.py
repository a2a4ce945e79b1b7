"""The relay's parameters and the :class:`LinkConfig` their values make.

``PARAMS`` are the ``Param`` specs the node declares (README.md's table is made from them);
the link model's fields are parameters of the same name, so :func:`link_config` builds the
model's settings from the values, reading the trace file.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

from ispace_common.params import AUTOSTART, Param, ParameterError, refusal_of

from ispace_delay.link import (
    DISTRIBUTIONS,
    LOSS_MODELS,
    TRACE_MODES,
    LinkConfig,
    LinkConfigError,
    load_trace,
)

_TYPE_RE = re.compile(r'[A-Za-z]\w*/(msg/)?[A-Za-z]\w*')
_PROB: dict[str, Any] = dict(low=0.0, high=1.0)

PARAMS = (
    Param('input_topic', 'input', 'topic to relay from', check=bool, check_text='not empty',
          read_only=True),
    Param('output_topic', 'output', 'topic to relay to', check=bool, check_text='not empty',
          read_only=True),
    Param('message_type', '', "message type, e.g. 'sensor_msgs/msg/Image'; empty: taken from "
          'the first publisher seen on input_topic', read_only=True,
          check=lambda v: v == '' or bool(_TYPE_RE.fullmatch(v)),
          check_text="empty or 'package/msg/Type'"),
    Param('delay', 0.0, 'fixed one-way delay [s]', low=0.0, high=3600.0),
    Param('jitter', 0.0, 'delay variation [s]: half-range (uniform) or sigma (others)',
          low=0.0, high=3600.0),
    Param('distribution', 'uniform', 'jitter distribution (netem tables, closed form)',
          choices=DISTRIBUTIONS),
    Param('correlation', 0.0, 'delay correlation with the previous message (netem rho)',
          **_PROB),
    Param('loss_model', 'random', 'random: loss/loss_correlation; gemodel: ge_*; state: p13..',
          choices=LOSS_MODELS),
    Param('loss', 0.0, 'random loss probability', **_PROB),
    Param('loss_correlation', 0.0, 'random loss correlation (netem rho)', **_PROB),
    Param('ge_p', 0.0, 'Gilbert-Elliott: good -> bad transition probability', **_PROB),
    Param('ge_r', 1.0, 'Gilbert-Elliott: bad -> good transition probability', **_PROB),
    Param('ge_1_h', 1.0, 'Gilbert-Elliott: loss probability in the bad state', **_PROB),
    Param('ge_1_k', 0.0, 'Gilbert-Elliott: loss probability in the good state', **_PROB),
    Param('p13', 0.0, '4-state Markov: gap (received) -> burst loss', **_PROB),
    Param('p31', 1.0, '4-state Markov: burst loss -> gap (received)', **_PROB),
    Param('p32', 0.0, '4-state Markov: burst loss -> burst (received)', **_PROB),
    Param('p23', 1.0, '4-state Markov: burst (received) -> burst loss', **_PROB),
    Param('p14', 0.0, '4-state Markov: gap (received) -> isolated loss', **_PROB),
    Param('duplicate', 0.0, 'probability that a message is sent twice', **_PROB),
    Param('duplicate_correlation', 0.0, 'duplication correlation (netem rho)', **_PROB),
    Param('reorder', 0.0, 'probability that a message skips the delay (sent at once)', **_PROB),
    Param('reorder_correlation', 0.0, 'reorder correlation (netem rho)', **_PROB),
    Param('reorder_gap', 1, 'only every reorder_gap-th message may skip the delay', low=1,
          high=1_000_000),
    Param('preserve_order', False, 'never release a message before the one sent before it'),
    Param('rate', 0.0, 'link rate [bytes/s] (serialisation delay); 0: unlimited', low=0.0),
    Param('queue_limit', 1000, 'messages in flight at most (tail drop); 0: unlimited', low=0,
          high=1_000_000),
    Param('deadline', 0.0, 'drop a message whose delay would exceed this [s]; 0: none',
          low=0.0, high=3600.0),
    Param('trace_file', '', 'file of measured one-way delays [s], one per line; replaces '
          'delay and jitter'),
    Param('trace_mode', 'replay', 'replay the trace in order (cycling) or sample it',
          choices=TRACE_MODES),
    Param('seed', 0, 'random seed; -1: from the OS (not reproducible)', low=-1,
          high=2**62),
    Param('input_domain', -1, "ROS domain of input_topic; -1: the node's own", low=-1,
          high=232, read_only=True),
    Param('output_domain', -1, "ROS domain of output_topic; -1: the node's own", low=-1,
          high=232, read_only=True),
    Param('diagnostics_period', 1.0, 'period of the statistics on diagnostics [s]',
          low=0.01, high=3600.0, read_only=True),
    Param('input_thread', True, 'take input_topic on a thread of its own that waits on that '
          "subscription alone; false: in the node's executor, ordered with its other "
          'callbacks (lockstep runs)', read_only=True),
    AUTOSTART,
)
# LinkConfig fields that are parameters of the same name
_MODEL_FIELDS = tuple(f for f in LinkConfig.__dataclass_fields__ if f != 'trace')
# the parameters a change of which rebuilds the link's settings
RELOAD = frozenset({*_MODEL_FIELDS, 'trace_file', 'seed'})


def link_config(values: Mapping[str, Any]) -> LinkConfig:
    """The LinkConfig from parameter values (the trace file is read here).

    :raises ParameterError: naming the parameter of the first bad value.
    """
    try:
        trace = load_trace(values['trace_file']) if values['trace_file'] else ()
        return LinkConfig(trace=trace, **{f: values[f] for f in _MODEL_FIELDS})
    except LinkConfigError as exc:
        field = 'trace_file' if exc.field == 'trace' else exc.field
        raise ParameterError(f'parameter {field!r}: {exc.text}') from exc


# The extra_check of the relay: why a would-be set of link settings is refused, or None.
check_combination = refusal_of(link_config)
