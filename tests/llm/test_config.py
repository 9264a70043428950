"""LLMConfig: validation names the field, TOML and command-line overrides, key by variable name."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from geomanip.errors import ConfigError
from geomanip.llm.config import (
    DUMMY_API_KEY,
    FIELD_NAMES,
    LLMConfig,
    add_llm_arguments,
    from_mapping,
)


def test_defaults_are_valid_and_frozen() -> None:
    cfg = LLMConfig()
    with pytest.raises(AttributeError):
        cfg.model = "x"  # type: ignore[misc]
    assert cfg.chat_url.endswith("/chat/completions")


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("timeout_s", 0.0),
        ("timeout_s", -1.0),
        ("temperature", 2.5),
        ("max_tokens", 0),
        ("max_retries", -1),
        ("repair_attempts", 0),
        ("video_frames", 0),
        ("base_url", "127.0.0.1:8000/v1"),
        ("model", " "),
        ("api_key_env", "sk-abc def"),
        ("max_tokens", "100"),
        ("structured_output", "yes"),
        ("timeout_s", float("nan")),
    ],
)
def test_bad_value_names_the_field(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=field):
        from_mapping({field: value})


def test_unknown_key_lists_valid_keys() -> None:
    with pytest.raises(ConfigError) as info:
        from_mapping({"modle": "gpt"})
    assert "modle" in str(info.value)
    for name in FIELD_NAMES:
        assert name in str(info.value)


def test_toml_top_level_and_llm_table(tmp_path: Path) -> None:
    flat = tmp_path / "flat.toml"
    flat.write_text('model = "m1"\ntimeout_s = 9\ncache_dir = "~/c"\n')
    nested = tmp_path / "nested.toml"
    nested.write_text('[llm]\nmodel = "m2"\nstructured_output = true\napi_key_env = ""\n')
    a = LLMConfig.from_toml(flat)
    b = LLMConfig.from_toml(nested)
    assert (a.model, a.timeout_s, a.cache_dir) == ("m1", 9.0, Path("~/c"))
    assert a.resolved_cache_dir == Path("~/c").expanduser()
    assert (b.model, b.structured_output, b.api_key_env) == ("m2", True, "")


def test_bad_toml_file_is_named(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("model = \n")
    with pytest.raises(ConfigError, match="bad.toml"):
        LLMConfig.from_toml(bad)
    with pytest.raises(ConfigError, match="does not exist"):
        LLMConfig.from_toml(tmp_path / "none.toml")


def test_command_line_overrides_file(tmp_path: Path) -> None:
    """Flags win over the file; flags not given keep the file's values."""
    f = tmp_path / "llm.toml"
    f.write_text('[llm]\nmodel = "file-model"\nbase_url = "http://h:1/v1"\ntemperature = 0.7\n')
    parser = argparse.ArgumentParser()
    add_llm_arguments(parser)
    args = parser.parse_args(["--config", str(f), "--model", "cli-model", "--replay",
                              "--api-key-env", "", "--no-structured-output"])
    cfg = LLMConfig.from_args(args)
    assert cfg.model == "cli-model"
    assert cfg.base_url == "http://h:1/v1"
    assert cfg.temperature == pytest.approx(0.7)
    assert cfg.replay is True
    assert cfg.api_key_env == ""
    assert cfg.structured_output is False


def test_no_flags_gives_defaults() -> None:
    parser = argparse.ArgumentParser()
    add_llm_arguments(parser)
    assert LLMConfig.from_args(parser.parse_args([])) == LLMConfig()


def test_key_comes_from_the_named_variable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MY_LLM_KEY", "secret-value")
    cfg = LLMConfig(api_key_env="MY_LLM_KEY")
    assert cfg.api_key() == "secret-value"
    assert "secret-value" not in repr(cfg) and "secret-value" not in str(cfg.as_dict())
    monkeypatch.delenv("MY_LLM_KEY")
    with pytest.raises(ConfigError, match="MY_LLM_KEY"):
        cfg.api_key()
    assert LLMConfig(api_key_env="").api_key() == DUMMY_API_KEY


def test_replace_validates() -> None:
    with pytest.raises(ConfigError, match="max_retries"):
        LLMConfig().replace(max_retries=-2)
