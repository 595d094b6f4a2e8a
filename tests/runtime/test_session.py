"""The ONNX Runtime session's CPU settings."""

from patriot.runtime.session import session_options


def test_threads_sleep_between_runs_and_the_thread_counts_hold():
    """ONNX Runtime's threads must not spin after a run (they would take the cores from the torch,
    OpenCV and SciPy work of the same step), and the intra-/inter-op counts are the ones asked."""
    options = session_options(threads=3)
    assert options.get_session_config_entry("session.intra_op.allow_spinning") == "0"
    assert options.intra_op_num_threads == 3
    assert options.inter_op_num_threads == 1
