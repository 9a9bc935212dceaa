"""Offline classification of joint logs of any periodic legged robot (issue 16, part 3).

``read_log`` (CSV or NPZ, ``io``) -> ``log_strides`` (stride boundaries from a phase channel,
a given period or one estimated from the signal; markers, ``strides``) -> ``build_table`` from
labelled logs and ``classify_log`` (``classify``), ``cross_validate`` by log (``crossval``,
which lists the logs it cannot use instead of stopping). Logs with the
env's own channels are classified exactly as the online wrapper does (``env_logs``). The
console script is ``rhex-logs`` (``cli``). numpy; torch only to train the ``logistic`` and
``mlp`` matchers and the raw-window baselines (``mlp``), imported when they train.
"""

from .classify import LogLabels, build_table, classify_log
from .crossval import LogFailure, cross_validate, folds_by_log, stride_logs
from .env_logs import classify_env_log, env_strides, is_env_log
from .io import JointLog, LogError, LogFormat, read_labelled_logs, read_log, write_log
from .log_table import LogTable
from .strides import estimate_period, log_strides

__all__ = ["JointLog", "LogError", "LogFormat", "LogLabels", "LogTable", "build_table",
           "classify_env_log", "classify_log", "cross_validate", "env_strides",
           "estimate_period", "folds_by_log", "is_env_log", "log_strides", "LogFailure",
           "read_labelled_logs", "read_log", "stride_logs", "write_log"]
