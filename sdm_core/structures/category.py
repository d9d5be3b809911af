"""Category specifications: labels, symmetric partners, the support look-up table, slot counts."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property

from .._validation import check_name
from ..exceptions import CategoryError
from .box import GROUND, FrozenDict
from .relations import SupportKind

__all__ = ["CategorySpec", "SupportRule"]


@dataclass(frozen=True)
class SupportRule:
    """The sub-structure kind the look-up table fixes for a (supporter label, supported label) pair.

    `axis` is set for ``side`` rules whose axis is fixed by the labels; None lets geometry decide.
    """

    kind: SupportKind
    axis: str | None = None


@dataclass(frozen=True, eq=False)
class CategorySpec:
    """Everything a category fixes as data (no code per category).

    Parameters
    ----------
    name : str
    labels : sequence of str
        The category's part types in their fixed order (part ``k`` of the representation vector is
        always ``labels[k]``'s slot).
    partners : mapping of str to str
        Symmetric partner of each label that has one (``arm_left`` <-> ``arm_right``); made mutual.
    support : mapping of (str, str) to SupportRule
        The paper's look-up table: (supporter label, supported label) -> sub-structure kind. The
        supporter may be ``"ground"``.
    max_count : mapping of str to int
        Most parts a shape may have of a label (default 1); the networks give each (label, index) pair
        its own slot.
    rules : mapping
        What a valid structure is (:mod:`sdm_core.support.validity`): ``exclusive`` (groups of labels
        of which one at most appears), ``together`` (labels that appear all or none), ``required``
        (labels every shape has). Partners appear together and the support table says who may hold
        whom without further data.
    anchors : sequence of str
        What holds the shape from outside: ``"ground"`` (the floor: parts at the lowest point stand on
        it, the default) and/or ``"ceiling"`` (parts at the highest point hang from it, a ceiling lamp).

    Examples
    --------
    >>> from sdm_core.categories import get_category
    >>> chair = get_category("chair")
    >>> chair.n_labels, chair.partner("arm_left"), chair.support_rule("leg_front_left", "seat").kind.value
    (10, 'arm_right', 'below')
    """

    name: str
    labels: tuple[str, ...]
    partners: Mapping[str, str] = field(default_factory=dict)
    support: Mapping[tuple[str, str], SupportRule] = field(default_factory=dict)
    max_count: Mapping[str, int] = field(default_factory=dict)
    description: str = ""
    anchors: tuple[str, ...] = ("ground",)
    rules: Mapping[str, tuple] = field(default_factory=dict)

    def __post_init__(self):
        put = object.__setattr__
        check_name(self.name, "name", error=CategoryError)
        labels = tuple(self.labels)
        if not labels:
            raise CategoryError(f"category {self.name!r}: `labels` must list at least one label; got none")
        for k, label in enumerate(labels):
            check_name(label, f"labels[{k}]", error=CategoryError)
            if label == GROUND:
                raise CategoryError(f"category {self.name!r}: `labels[{k}]` must not be {GROUND!r} (reserved)")
        if len(set(labels)) != len(labels):
            dup = sorted({x for x in labels if labels.count(x) > 1})
            raise CategoryError(f"category {self.name!r}: `labels` must be unique; got {dup} more than once")
        put(self, "labels", labels)
        known = set(labels)

        partners: dict[str, str] = {}
        for a, b in dict(self.partners).items():
            for label in (a, b):
                if not isinstance(label, str) or label not in known:
                    raise CategoryError(f"category {self.name!r}: `partners` names unknown label {label!r}; "
                                        f"labels are {list(labels)}")
            if a == b:
                raise CategoryError(f"category {self.name!r}: `partners.{a}` must be another label; got itself")
            for x, y in ((a, b), (b, a)):
                if partners.get(x, y) != y:
                    raise CategoryError(f"category {self.name!r}: `partners.{x}` is both {partners[x]!r} and "
                                        f"{y!r}; a label has at most one partner")
                partners[x] = y
        put(self, "partners", FrozenDict(partners))

        rules: dict[tuple[str, str], SupportRule] = {}
        for key, rule in dict(self.support).items():
            if not (isinstance(key, tuple) and len(key) == 2):
                raise CategoryError(f"category {self.name!r}: `support` keys must be (supporter, supported) "
                                    f"label pairs; got {key!r}")
            supporter, supported = key
            if supporter not in known and supporter != GROUND:
                raise CategoryError(f"category {self.name!r}: `support` supporter {supporter!r} is not a label")
            if supported not in known:
                raise CategoryError(f"category {self.name!r}: `support` supported {supported!r} is not a label")
            if not isinstance(rule, SupportRule):
                raise CategoryError(f"category {self.name!r}: `support[{supporter}, {supported}]` must be a "
                                    f"SupportRule; got {rule!r}")
            if supporter == GROUND and rule.kind is not SupportKind.BELOW:
                raise CategoryError(f"category {self.name!r}: the ground supports only from 'below'; got "
                                    f"{rule.kind.value!r} for {supported!r}")
            rules[(supporter, supported)] = rule
        put(self, "support", FrozenDict(rules))

        counts = {label: 1 for label in labels}
        for label, count in dict(self.max_count).items():
            if label not in known:
                raise CategoryError(f"category {self.name!r}: `max_count` names unknown label {label!r}")
            if isinstance(count, bool) or not isinstance(count, int) or count < 1:
                raise CategoryError(f"category {self.name!r}: `max_count.{label}` must be an integer >= 1; "
                                    f"got {count!r}")
            counts[label] = count
        put(self, "max_count", FrozenDict(counts))
        anchors = tuple(self.anchors) if isinstance(self.anchors, (list, tuple)) else None
        if not anchors or any(a not in ("ground", "ceiling") for a in anchors) or len(set(anchors)) != len(anchors):
            raise CategoryError(f"category {self.name!r}: `anchors` must list 'ground' and/or 'ceiling' (what holds "
                                f"the shape from outside); got {self.anchors!r}")
        put(self, "anchors", anchors)
        put(self, "rules", FrozenDict(self._checked_rules(known)))

    def _checked_rules(self, known) -> dict:
        rules = dict(self.rules or {})
        unknown = sorted(set(rules) - {"exclusive", "together", "required"})
        if unknown:
            raise CategoryError(f"category {self.name!r}: `rules` has unknown keys {unknown}; use exclusive, "
                                "together and required")
        out = {}
        for key in ("exclusive", "together"):
            if key not in rules:
                continue
            groups = rules[key]
            if not isinstance(groups, (list, tuple)) or not all(isinstance(g, (list, tuple)) and g for g in groups):
                raise CategoryError(f"category {self.name!r}: `rules.{key}` must be a list of non-empty label lists; "
                                    f"got {groups!r}"[:300])
            for k, group in enumerate(groups):
                for label in group:
                    if label not in known:
                        raise CategoryError(f"category {self.name!r}: `rules.{key}[{k}]` names unknown label "
                                            f"{label!r}")
            out[key] = tuple(tuple(g) for g in groups)
        if "required" in rules:
            required = rules["required"]
            if not isinstance(required, (list, tuple)) or any(label not in known for label in required):
                raise CategoryError(f"category {self.name!r}: `rules.required` must be a list of its labels; got "
                                    f"{required!r}"[:300])
            out["required"] = tuple(required)
        return out

    @property
    def n_labels(self) -> int:
        return len(self.labels)

    def label_index(self, label: str) -> int:
        try:
            return self.labels.index(label)
        except ValueError:
            raise CategoryError(f"label {label!r} is not in category {self.name!r}; "
                                f"labels are {list(self.labels)}") from None

    def has_label(self, label: str) -> bool:
        return label in self.labels

    @cached_property
    def slots(self) -> tuple[tuple[str, int], ...]:
        """(label, index) pairs in representation order: each label's slots in a row.

        >>> from sdm_core.categories import get_category
        >>> get_category("mug").slots
        (('body', 0), ('handle', 0))
        """
        return tuple((label, k) for label in self.labels for k in range(self.max_count[label]))

    @property
    def n_slots(self) -> int:
        return len(self.slots)

    def partner(self, label: str) -> str | None:
        """The symmetric partner label, or None."""
        return self.partners.get(label)

    def support_rule(self, supporter_label: str, supported_label: str) -> SupportRule | None:
        """The look-up table's rule for the pair, or None when the table has none."""
        return self.support.get((supporter_label, supported_label))

    def __repr__(self) -> str:
        return f"CategorySpec({self.name!r}, n_labels={self.n_labels}, n_slots={self.n_slots})"
