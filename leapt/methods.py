"""The method registry: every world model the project builds, trains, runs and shows, one entry each.

An entry (:class:`Method`) says everything that differs between methods: the model class that
builds it, its display name and colour, the model settings it reads, whether it is a baseline and
whether it has a discrete hidden part with a codebook q(h | y). Nothing else in the project
branches on a method's name; it asks the registry. Adding a method is one module (a
:class:`leapt.models.base.WorldModel` subclass) and one line in :data:`REGISTRY` (or, in a test,
``REGISTRY[name] = Method(...)``).

The model class is named as ``"module:Class"`` and imported on first build, as the task registry
does it (`study.tasks`): this module imports only the standard library, so the CLI's parsers and `study.names` read
the methods without importing torch.

:data:`METHODS`, :data:`TRAINABLE`, :data:`BASELINES` and :data:`CONTENDERS` are live,
read-only views of the registry (tuples in use: iterate, index, ``in``, ``len``, compare): a
method registered at run time is in every one of them, including where they were imported before.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

PERSPECTIVE = "perspective"  #: the name of the d_chi model beside the methods

#: The `leapt.config.ModelConfig` fields every world model (and d_chi) reads.
SHARED = ("channels", "embed", "hidden", "s_dim", "heads", "layers", "max_len", "kl_dyn", "kl_rep", "free_nats")
#: The fields only LEAPT's hidden part h reads (its codebook, h prior and y decoder).
H_PART = ("h_groups", "h_classes", "unimix", "h_kl_dyn", "h_kl_rep", "h_rep_free", "entropy_bonus",
          "confidence_bonus", "y_detach_s", "prior_prev_h", "h_prev_dropout", "prior_feat", "prior_prev_s")
#: The field only Baseline-S reads (the y inputs it drops in training).
Y_DROP = ("y_drop",)


@dataclass(frozen=True)
class Method:
    """One method: what the library builds and what the study shows of it."""

    model: str  #: its `WorldModel` subclass, "module:Class" (imported on first build)
    display: str  #: the name in figures, recordings and the report
    rgb: tuple[int, int, int]  #: its colour everywhere (`study.names.METHOD_RGB`)
    #: the `ModelConfig` fields it reads: a change to any other leaves its trained models current
    reads: tuple[str, ...] = SHARED
    #: a baseline: the evaluation's targets hold the other methods ("contenders") against it
    baseline: bool = False
    #: a discrete hidden part h with a codebook q(h | y): the check table's codebook purity and
    #: the re-seed rule of training apply to it
    codebook: bool = False
    options: Mapping[str, Any] = field(default_factory=dict)  #: keyword arguments of the class after (specs, cfg)

    def model_class(self) -> type:
        """The model class (its module imported now)."""
        module, _, cls = self.model.partition(":")
        return getattr(importlib.import_module(module), cls)


#: The registry: name -> entry, in the order figures, tables and recordings list the methods.
#: Colours: four hues of the Okabe-Ito palette (safe for the common colour-vision deficiencies,
#: readable on the viewer's dark and the figures' white background), LEAPT warm, baselines cool.
REGISTRY: dict[str, Method] = {
    "leapt_transformer": Method("leapt.models.leapt:LeaptModel", "LEAPT-Transformer", (230, 159, 0),
                                (*SHARED, *H_PART), codebook=True, options={"inference_kind": "transformer"}),
    "leapt_gru": Method("leapt.models.leapt:LeaptModel", "LEAPT-GRU", (204, 121, 167),
                        (*SHARED, *H_PART), codebook=True, options={"inference_kind": "gru"}),
    "baseline_s": Method("leapt.models.mssm:MSSMModel", "Baseline-S", (0, 114, 178), (*SHARED, *Y_DROP), baseline=True),
    "baseline_d": Method("leapt.models.deterministic:DeterministicModel", "Baseline-D", (0, 158, 115), SHARED,
                         baseline=True),
}


def method(name: str) -> Method:
    """The entry of method `name`; a clear error for an unknown name."""
    if name not in REGISTRY:
        raise ValueError(f"unknown method {name!r}; expected one of {', '.join(REGISTRY)}")
    return REGISTRY[name]


def reads(name: str) -> tuple[str, ...]:
    """The model settings that method `name`, or d_chi (:data:`PERSPECTIVE`: the shared ones), reads."""
    return SHARED if name == PERSPECTIVE else method(name).reads


class Names(Sequence[str]):
    """A read-only, live tuple of names, recomputed from the registry at every use."""

    def __init__(self, names: Callable[[], tuple[str, ...]]):
        self._names = names

    def __getitem__(self, i):
        return self._names()[i]

    def __len__(self) -> int:
        return len(self._names())

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())

    def __contains__(self, name: object) -> bool:
        return name in self._names()

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Sequence) or isinstance(other, str):
            return NotImplemented
        return tuple(self) == tuple(other)

    def __hash__(self) -> int:
        return hash(tuple(self))

    def __repr__(self) -> str:
        return repr(tuple(self))


class Attribute(Mapping[str, Any]):
    """A read-only, live mapping: method name -> one attribute of its entry (e.g. ``rgb``),
    optionally converted (e.g. to a hex string)."""

    def __init__(self, attribute: str, convert: Callable[[Any], Any] | None = None):
        self._attribute, self._convert = attribute, convert

    def __getitem__(self, name: str) -> Any:
        value = getattr(REGISTRY[name], self._attribute)
        return value if self._convert is None else self._convert(value)

    def __iter__(self) -> Iterator[str]:
        return iter(tuple(REGISTRY))

    def __len__(self) -> int:
        return len(REGISTRY)

    def __repr__(self) -> str:
        return repr(dict(self))


def _methods() -> tuple[str, ...]:
    return tuple(REGISTRY)


def _trainable() -> tuple[str, ...]:
    return (*REGISTRY, PERSPECTIVE)


def _baselines() -> tuple[str, ...]:
    return tuple(m for m, e in REGISTRY.items() if e.baseline)


def _contenders() -> tuple[str, ...]:
    return tuple(m for m, e in REGISTRY.items() if not e.baseline)


# (module-level functions, not lambdas: a view pickles, e.g. inside a config sent to a worker)
METHODS = Names(_methods)  #: every method, in registry order
TRAINABLE = Names(_trainable)  #: what `leapt.train` trains: the methods and d_chi
BASELINES = Names(_baselines)  #: the baselines
CONTENDERS = Names(_contenders)  #: every method that is not a baseline (the LEAPT models)
