"""The command line as a hostile user meets it: every mistake is one line naming what was wrong."""
import pytest

from gaitsim.cli import main
from gaitsim.core.model import ModelNotFound, compiled_models, load_model


@pytest.mark.parametrize("name, says", [
    ("nosuch", "compiled model 'nosuch' not found"),
    ("../../etc/passwd", "must be a Python identifier"),
    ("sim", "gaitsim._sim is not a compiled model"),
])
def test_an_unknown_model_is_one_line_listing_the_models_there_are(name, says, capsys):
    with pytest.raises(ModelNotFound, match=says):
        load_model(name)
    assert main(["parameters", "--model", name]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gaitsim: ") and says in err and len(err.strip().splitlines()) == 1
    assert {"gait2d", "foot_rigid2", "foot_toe"} <= set(compiled_models())


def test_diagnose_says_when_catalog_swallowed_the_recordings(capsys):
    assert main(["diagnose", "--catalog", "midfoot", "stance.csv"]) == 2
    assert "--catalog took every word after it: midfoot stance.csv" in capsys.readouterr().err
