"""Bad notebook parameters fail in the first cell with a message naming the parameter.

(The notebooks themselves run at smoke scale under ``pytest --nbval-lax notebooks/``.)
"""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow  # each case starts a Jupyter kernel


@pytest.mark.parametrize(
    "notebook, parameters, message",
    [
        ("results", {"robot": "hopper"}, "parameter 'robot'"),
        ("results", {"profile": "huge"}, "parameter 'profile'"),
        ("lambda_study", {"max_parallel": "two"}, "parameter 'max_parallel'"),
        ("tasks", {"rollout_steps": "many"}, "parameter 'rollout_steps'"),
    ],
)
def test_bad_parameters_fail_in_the_first_cell(notebook, parameters, message, tmp_path):
    import papermill

    with pytest.raises(papermill.PapermillExecutionError) as exc:
        papermill.execute_notebook(str(ROOT / "notebooks" / f"{notebook}.ipynb"),
                                   str(tmp_path / "out.ipynb"), parameters=parameters,
                                   kernel_name="python3", progress_bar=False,
                                   cwd=str(ROOT / "notebooks"))
    assert message in str(exc.value)
    assert exc.value.exec_count <= 3  # parameters, injected parameters, the check
