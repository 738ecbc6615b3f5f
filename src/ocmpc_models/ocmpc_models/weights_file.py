"""The one weights-file format of the project: `<name>.safetensors` + `<name>.json` (config), never
pickles.

`save_weights` writes both atomically. `load_weights` refuses — with a message naming the file — a
missing or unreadable file, a config of another model kind or with other settings than the caller's
expectation, and any tensor whose name or shape differs from the model's own. Nothing is unpickled:
safetensors holds raw tensors and the config is plain JSON.
"""

from __future__ import annotations

import json
import os
from pathlib import Path


class WeightsError(ValueError):
    """A weights file that cannot be used; the message names the file and the reason."""


def weights_paths(stem: Path | str) -> tuple[Path, Path]:
    """(tensors, config) files of a weights stem (a suffix given is dropped)."""
    stem = Path(stem)
    if stem.suffix in (".safetensors", ".json"):
        stem = stem.with_suffix("")
    return stem.with_suffix(".safetensors"), stem.with_suffix(".json")


def save_weights(stem: Path | str, state_dict: dict, config: dict) -> Path:
    """Write `<stem>.safetensors` and `<stem>.json`; returns the safetensors path. A file that
    is a symlink (models/ links to the weights shipped in src/<package>/models) is written where
    it points, so the link stays."""
    from safetensors.torch import save_file

    tensors_path, config_path = (Path(os.path.realpath(p)) for p in weights_paths(stem))
    tensors_path.parent.mkdir(parents=True, exist_ok=True)
    tmp_t, tmp_c = (
        tensors_path.with_suffix(".safetensors.partial"),
        config_path.with_suffix(".json.partial"),
    )
    save_file(
        {k: v.detach().cpu().contiguous() for k, v in state_dict.items()},
        str(tmp_t),
        metadata={"kind": str(config.get("kind", ""))},
    )
    tmp_c.write_text(json.dumps(config, indent=2, sort_keys=True))
    os.replace(tmp_c, config_path)
    os.replace(tmp_t, tensors_path)
    return tensors_path


def read_config(stem: Path | str, kind: str) -> dict:
    _, config_path = weights_paths(stem)
    if not config_path.is_file():
        raise WeightsError(f"{config_path}: model config not found")
    try:
        config = json.loads(config_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise WeightsError(f"{config_path}: not valid JSON ({exc})") from exc
    if not isinstance(config, dict) or config.get("kind") != kind:
        found = config.get("kind") if isinstance(config, dict) else type(config).__name__
        raise WeightsError(f"{config_path}: holds a '{found}' model, expected '{kind}'")
    return config


def load_weights(stem: Path | str, expected_shapes: dict, device: str = "cpu") -> dict:
    """Tensors of `<stem>.safetensors`, checked name-by-name and shape-by-shape against
    `expected_shapes`.
    """
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    tensors_path, _ = weights_paths(stem)
    if not tensors_path.is_file():
        raise WeightsError(f"{tensors_path}: weights file not found")
    with open(tensors_path, "rb") as f:
        head = f.read(9)  # safetensors: u64 header length, then the JSON header's "{"
    if head[8:9] != b"{" and (
        head[:1] == b"\x80" or head[:2] == b"PK"
    ):  # a pickle or a torch.save zip
        raise WeightsError(
            f"{tensors_path}: looks like a pickle/torch.save file; refusing to load it "
            "(only safetensors weights are accepted)"
        )
    try:
        tensors = load_file(str(tensors_path), device=device)
    except (SafetensorError, OSError, ValueError) as exc:
        raise WeightsError(f"{tensors_path}: not a valid safetensors file ({exc})") from exc
    missing = sorted(set(expected_shapes) - set(tensors))
    extra = sorted(set(tensors) - set(expected_shapes))
    if missing or extra:
        raise WeightsError(
            f"{tensors_path}: tensors do not match the model (missing {missing[:5]}, "
            f"unexpected {extra[:5]}); was it trained with another config?"
        )
    wrong = [
        f"{k}: file {tuple(tensors[k].shape)} vs model {tuple(s)}"
        for k, s in expected_shapes.items()
        if tuple(tensors[k].shape) != tuple(s)
    ]
    if wrong:
        raise WeightsError(
            f"{tensors_path}: tensor shapes do not match the model config: {'; '.join(wrong[:5])}"
        )
    return tensors


def config_from_dict(config_cls, d: dict, kind: str):
    """Build a config dataclass from a weights-file config, refusing keys it does not know."""
    from dataclasses import fields

    known = {f.name for f in fields(config_cls)}
    unknown = sorted(set(d) - known - {"kind", "training"})
    if unknown:
        raise WeightsError(f"'{kind}' config has unknown keys {unknown}")
    return config_cls(**{k: v for k, v in d.items() if k in known})


class WeightsFileModule:
    """Mixin for an nn.Module with a dataclass `self.config`: save/load as safetensors + JSON.

    Subclasses set KIND (the config's "kind") and CONFIG (the config dataclass).
    """

    KIND: str = ""
    CONFIG: type = object

    def save(self, stem: Path | str, training: dict | None = None) -> Path:
        from dataclasses import asdict

        config = {"kind": self.KIND, **asdict(self.config)}
        if training:
            config["training"] = training
        return save_weights(stem, self.state_dict(), config)

    @classmethod
    def load(cls, stem: Path | str, device: str = "cpu"):
        """Load `<stem>.safetensors` + `<stem>.json`; refuses mismatched or foreign files
        (WeightsError).
        """
        model = cls(config_from_dict(cls.CONFIG, read_config(stem, cls.KIND), cls.KIND))
        expected = {k: v.shape for k, v in model.state_dict().items()}
        model.load_state_dict(load_weights(stem, expected, device))
        return model.to(device).eval()


def resolve_weights(name_or_path: str, package: str) -> Path:
    """A weights stem from a path (as given, relative to the working directory) or, failing that, a
    name shipped in `<package share>/models/` by colcon; raises WeightsError listing where it
    looked.
    """
    given = Path(name_or_path)
    candidates = [given]
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory(package)) / "models" / given.name)
    except (ImportError, LookupError, OSError, ValueError):  # no ROS here, or not installed
        pass
    for stem in candidates:
        if (
            stem.with_suffix(".safetensors").is_file()
            or Path(str(stem) + ".safetensors").is_file()
        ):
            return stem
    raise WeightsError(
        f"weights '{name_or_path}' not found (looked at {', '.join(str(c) for c in candidates)})"
    )
