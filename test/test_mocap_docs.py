"""docs/vz4000.md lists every configuration key with the default and range the schema has."""

from pathlib import Path

from dmp_recognition.mocap.config import config_reference

DOC = Path(__file__).resolve().parents[1] / "docs" / "vz4000.md"


def test_configuration_table_matches_the_schema():
    text = DOC.read_text()
    start = text.index("test_mocap_docs keeps it current -->\n") + len("test_mocap_docs keeps it current -->\n")
    end = text.index("<!-- end of generated table -->")
    assert text[start:end] == config_reference(), (
        "docs/vz4000.md is out of date: paste dmp_recognition.mocap.config.config_reference() into it"
    )
