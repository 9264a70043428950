"""Selecting the candidate mask that shows a named part: the "select" half of the scheme.

A :class:`PartSelector` gets a part ("the rim of the hoop"), the observation and the candidate
masks, and answers with a :class:`Selection`: the mask (possibly a union of candidates) and an
optional *geometry hint*, the name of a mask operation (:mod:`geomanip.perception.mask_ops`)
that turns the mask into the geometric component ("left edge").

:class:`LabelSelector` is the offline selector: it maps the program's free-text object and
part words onto a vocabulary of the scene's part labels
(a :class:`~geomanip.envs.vocabulary.SceneVocabulary` the environment adapter gives:
:meth:`LabelSelector.from_vocabulary`), and says which mapping it made
(:class:`Resolution`, recorded as the selection's ``reason``). Names are compared in normal
form (:mod:`geomanip.perception.names`: lower case, no articles, singular words, hyphens as
spaces).

**The object** (:meth:`LabelSelector.match_object`), first rule that applies:

1. an exact name of an object ("orange ball"), or a *part name* ("the backboard" = the
   backboard of the hoop); a name several objects share (LIBERO's two black bowls, instances
   of one category) chooses by rule 4 and records the choice — a referring expression
   (:mod:`geomanip.perception.referring`) decides between instances from geometry;
2. the noun without colour and size words: the objects whose name has that noun ("the small
   orange ball" → "ball"), else whose name occurs in the text as whole words, longest first
   ("the red button box" → "button box");
3. a vague noun ("object", "thing", "item", or none) with colour words: the one object of
   those colours ("the green object" → the ring, whose handle is green); with no colour: the
   scene's one movable object;
4. several objects left: those whose colours include the text's colours, then the longest
   matching name, then movable objects, then scene order — the choice is recorded;
5. fuzzy: word overlap with per-word edit distance (:func:`~geomanip.perception.names.fuzzy_score`
   ≥ 0.5, the best score; "basketbal hop" → "basketball hoop").

A colour that does not match the object found ("the red cube" for a blue cube) is recorded,
not an error. No rule applies → :class:`~geomanip.errors.PerceptionError` listing every
object's names (and, for words like "gripper", saying that the robot is ``… of the robot``).

**The part** (:meth:`LabelSelector.resolve_part`), on the object found:

1. an exact part word of the object → its labels;
2. a generic word ("body", "surface", …), the object's own name or a name of the same
   object ("the red button of the button") → the object's default labels (or the part a
   part name means);
2b. a part phrase "X of Y" (a reference of four or more segments, "the center of the handle
   of the door of the cabinet": part "handle of door" of the cabinet) → X resolved by these
   rules on what Y names: another scene object or a part name (the door: its handle; "the
   head of the nail of the box" → the nail's head), or a part word of this object (X a
   geometry, generic or part word on that part); kept only when it stays on Y's object and is
   no fallback, else the rules below go on with the whole phrase;
3. a geometry phrase at the start ("left edge of the handle", "bottom surface") → its mask
   operation, on the rest resolved by rules 1, 2, 4 (nothing left: the default labels);
4. a part word contained in the text as whole words, longest first ("shelf opening" →
   "opening");
5. a geometry phrase anywhere in the text ("handle top" → ``top surface`` of the handle), the
   other words resolved by rules 1, 2, 4, 6 or 7;
6. the part words without colour and size words ("the small knob" → "knob"), by rules 1, 2
   and 4;
7. the part phrase is a name of *another* scene object or a part name of one, exactly or by
   its noun with colours choosing: "the red button of the yellow box" → the red button, "the
   red handle of the grey box" → the handle's grip; else a part word of another object in
   the phrase ("the handle bar of the safe" → the door's handle); the mapping names that
   object;
8. a part word within edit distance ("hnadle" → "handle");
8b. a word for a small protruding part (:data:`~geomanip.perception.names.PROTRUDING_PART_WORDS`:
   "tab", "grip", "knob", "lever", colours dropped) that the object lacks → its handle-like
   part when it has one ("the green tab of the round ring" → the ring's handle; also as the
   rest of a geometry phrase, rule 5);
Whole-object mappings of a *support* (:attr:`SceneObject.support_op`: the table) get its
operation: "the surface of the table", "the tabletop", "the table" → op ``top surface`` (its
top layer), so a height above it is a height above the top, not above the centre of the
whole table (legs included).

9. anything else → the object's default labels, the whole object, recorded as a fallback
   (:attr:`Resolution.fallback`; :func:`fallback_parts` lists a program's fallbacks).

Geometry words and their operations: :data:`~geomanip.perception.names.PART_GEOMETRY` and
every mask-operation name (``bottom surface``/``top surface``/``front face``/``back face``
are depth layers, ``rim`` the mask's boundary band — "edge", "opening", "ring" —, ``tip``,
``left edge`` …).

:func:`unmappable_parts` runs these rules over a whole program before it is executed, so a
planner can ask the model again about the names no object in the scene could mean.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from geomanip.envs.base import CandidatePart, Observation
from geomanip.envs.vocabulary import SceneObject, SceneVocabulary
from geomanip.errors import PerceptionError
from geomanip.perception.backproject import backproject_observation
from geomanip.perception.candidates import CandidateMask, union
from geomanip.perception.names import (
    GENERIC_PART_WORDS,
    HANDLE_PART_WORDS,
    PROTRUDING_PART_WORDS,
    VAGUE_NOUNS,
    contains_words,
    fuzzy_score,
    geometry_op,
    is_robot_name,
    normal_form,
    split_attributes,
    words_match,
    words_of,
)
from geomanip.perception.referring import (
    AMBIGUITY_MARGIN,
    ReferringError,
    ReferringPhrase,
    Score,
    parse_referring,
    score_candidates,
)
from geomanip.program.ir import DEFAULT_PART, PartRef, TaskProgram

log = logging.getLogger(__name__)

__all__ = [
    "GENERIC_PART_WORDS",
    "Binding",
    "LabelSelector",
    "ObjectMatch",
    "PartSelector",
    "Resolution",
    "Selection",
    "fallback_parts",
    "normalise",
    "unmappable_parts",
]

FUZZY_MIN_SCORE = 0.5
"""Least :func:`~geomanip.perception.names.fuzzy_score` of a fuzzy object match."""


@dataclass(frozen=True)
class Selection:
    """The answer of a selector.

    Attributes:
        candidate: the selected mask; a union when several candidates were merged. May be
            empty when the part is known but not visible (the parser then falls back).
        geometry_hint: a mask-operation name to apply to the mask, or None.
        members: segment ids of the candidates that make up ``candidate``.
        reason: how the selection was made, for reports.
        carve: how the selected object's parts are carved from its own cloud, as its
            vocabulary declares (:attr:`~geomanip.envs.vocabulary.SceneObject.carve`), or ``""``.
    """

    candidate: CandidateMask
    geometry_hint: str | None = None
    members: tuple[int, ...] = ()
    reason: str = ""
    carve: str = ""


class PartSelector(Protocol):
    """Chooses the candidate mask that shows ``part``."""

    def select(self, part: PartRef, obs: Observation, candidates: Sequence[CandidateMask]) -> Selection: ...


def normalise(text: str) -> str:
    """Lower case, single spaces, no leading article, ``_``/``-`` as spaces (the program's own
    normalisation; the selector compares in :func:`~geomanip.perception.names.normal_form`)."""
    import re

    t = " ".join(text.lower().replace("_", " ").replace("-", " ").split())
    return re.sub(r"^(the|a|an) ", "", t)


@dataclass(frozen=True)
class ObjectMatch:
    """Which scene object an object name means, and why.

    Attributes:
        obj: the object.
        how: the rule that matched, in words ("name 'orange ball'", "colour 'green' of a
            vague noun 'object'", "fuzzy: 'basketbal' ≈ 'basketball' (score 1.00)").
        part_word: the part a *part name* means ("backboard"), else None.
        fuzzy: the match was fuzzy (or chose between several objects).
        referring: the object phrase was a referring expression ("black bowl next to the
            plate"): its head found ``obj`` offline, and the instance it means is chosen from
            geometry when the part is selected (:meth:`LabelSelector.select`); else None.
    """

    obj: SceneObject
    how: str
    part_word: str | None = None
    fuzzy: bool = False
    referring: ReferringPhrase | None = None


@dataclass(frozen=True)
class Binding:
    """Which instance an object phrase was bound to for the rest of the episode, and why.

    Attributes:
        phrase: the phrase as bound (a referring expression's canonical text, or the bare name).
        key: the instances' group (their category, or the object's first name).
        label: the chosen instance's label (its first default label).
        relation: the relation scored (``"next_to"`` …), ``""`` for a bare name, ``"all"``.
        scores: every instance's score, best first (empty when nothing was scored).
        warning: why the choice may be wrong (the best two within the margin, a landmark
            not seen, several instances and no relation), or ``""``.
    """

    phrase: str
    key: str
    label: str
    relation: str = ""
    scores: tuple[Score, ...] = ()
    warning: str = ""

    @property
    def text(self) -> str:
        best = ", ".join(f"{s.label} {s.score:.3f} ({s.detail})" for s in self.scores)
        why = f" by {self.relation}: {best}" if self.scores else ""
        warn = f" — WARNING: {self.warning}" if self.warning else ""
        return f"{self.phrase!r} bound to {self.label}{why}{warn}"

    def to_json(self) -> dict[str, object]:
        return {"phrase": self.phrase, "key": self.key, "label": self.label,
                "relation": self.relation, "scores": [x.to_json() for x in self.scores],
                "warning": self.warning, "text": self.text}


@dataclass(frozen=True)
class Resolution:
    """The mapping the selector made for one part: object, labels and mask operation.

    Attributes:
        part: the part as the program names it.
        object_name: the scene object's first name.
        labels: the candidate labels meant.
        op: the mask operation applied to them, or None.
        object_how: how the object was found (:attr:`ObjectMatch.how`).
        part_how: how the part was found ("part word 'rim'", "geometry 'bottom surface' → op
            'bottom surface' of the default parts", "unknown part word 'window': default
            parts (whole object)").
        fallback: the part word named nothing known, so the whole object is used.
        fuzzy: the object or the part was matched fuzzily.
        whole: the mapping is the object as a whole (its default labels, no operation).
    """

    part: PartRef
    object_name: str
    labels: tuple[str, ...]
    op: str | None
    object_how: str
    part_how: str
    fallback: bool = False
    fuzzy: bool = False
    whole: bool = False

    @property
    def text(self) -> str:
        """The mapping in one line, for reports:
        ``'the round ring of the green object' → object 'round ring' (name 'green object'),
        part 'round ring' (part word 'round ring') → labels asmbly_peg.ring``."""
        op = f" + op {self.op!r}" if self.op else ""
        return (f"{self.part.key!r} → object {self.object_name!r} ({self.object_how}), "
                f"part {self.part.part!r} ({self.part_how}) → labels {'+'.join(self.labels)}{op}")

    def to_json(self) -> dict[str, object]:
        """Plain data for run records."""
        return {"part": self.part.key, "object": self.object_name, "labels": list(self.labels),
                "op": self.op, "object_how": self.object_how, "part_how": self.part_how,
                "fallback": self.fallback, "fuzzy": self.fuzzy, "whole": self.whole,
                "mapping": self.text}


def _unique(objs: Iterable[SceneObject]) -> list[SceneObject]:
    """Distinct objects by identity, in order (a SceneObject holds mappings: not hashable)."""
    out: list[SceneObject] = []
    for o in objs:
        if not any(o is x for x in out):
            out.append(o)
    return out


@dataclass(frozen=True)
class _Name:
    """One name of an object in normal form (a part name carries the part it means)."""

    text: str
    colours: tuple[str, ...]
    noun: str
    obj: SceneObject
    part_word: str | None


class LabelSelector:
    """Offline selector: free-text program words → scene part labels via a vocabulary (see the
    module docstring for the rules).

    Args:
        objects: the scene's objects with their names, part words and default parts.
        all_parts: every candidate the scene can show (segment id, label), visible or not;
            with it, a known but hidden part gives an empty selection (for the parser's
            ground-truth fallback) instead of an error.
    """

    def __init__(self, objects: Sequence[SceneObject], all_parts: Sequence[CandidatePart] = ()) -> None:
        if not objects:
            raise PerceptionError("a LabelSelector needs at least one vocabulary object")
        self.objects = tuple(objects)
        self.all_parts = tuple(all_parts)
        names: list[_Name] = []
        for o in self.objects:
            for n in o.names:
                w = words_of(n)
                names.append(_Name(" ".join(w), *split_attributes(w), o, None))
            for n, pw in o.part_names.items():
                w = words_of(n)
                names.append(_Name(" ".join(w), *split_attributes(w), o, pw))
        self._names = tuple(names)
        self._name_texts = frozenset(n.text for n in names)
        self._cache: dict[PartRef, Resolution] = {}
        self._by_phrase: dict[str, tuple[SceneObject, Binding]] = {}
        self._by_key: dict[str, tuple[SceneObject, Binding]] = {}
        self._bindings: list[Binding] = []

    @classmethod
    def from_vocabulary(cls, vocab: SceneVocabulary) -> LabelSelector:
        """The selector of a scene vocabulary the environment adapter gives
        (``env.scene_vocabulary()``, or :func:`geomanip.envs.metaworld_scene.metaworld_vocabulary`
        / :func:`geomanip.envs.libero_scene.libero_vocabulary` before an environment exists)."""
        return cls(vocab.objects, vocab.all_parts)

    @classmethod
    def for_metaworld(cls, task: str, all_parts: Sequence[CandidatePart] = ()) -> LabelSelector:
        """Deprecated shorthand kept for existing callers (tests):
        ``from_vocabulary(metaworld_vocabulary(task, all_parts))``. Perception itself holds no
        environment's vocabulary; new code asks the adapter or the environment's module.

        Raises:
            PerceptionError: an unknown task (the message lists the valid ones).
        """
        from geomanip.envs.metaworld_scene import metaworld_vocabulary
        from geomanip.errors import EnvError

        try:
            vocab = metaworld_vocabulary(task, all_parts)
        except EnvError as exc:
            raise PerceptionError(str(exc)) from exc
        return cls.from_vocabulary(vocab)

    # -------------------------------------------------------------- bindings
    @property
    def bindings(self) -> tuple[Binding, ...]:
        """The bindings made so far in this episode, in order."""
        return tuple(self._bindings)

    def reset_bindings(self) -> None:
        """Forget every binding (a new episode)."""
        self._by_phrase.clear()
        self._by_key.clear()
        self._bindings.clear()

    # -------------------------------------------------------------- objects
    def valid_names(self) -> str:
        """Every object's names, for error messages."""
        return "; ".join(", ".join(o.names) for o in self.objects)

    def find_object(self, obj: str) -> SceneObject:
        """The scene object ``obj`` names (see :meth:`match_object`)."""
        return self.match_object(obj).obj

    def match_object(self, obj: str) -> ObjectMatch:
        """The scene object ``obj`` names and the rule that found it.

        Raises:
            PerceptionError: no object in the scene is plausibly meant; lists every name.
        """
        found = self._match_object(obj, fuzzy=True)
        if found is not None:
            return found
        try:
            parse_referring(normal_form(obj), names=tuple(self._name_texts))
        except ReferringError as exc:
            raise ReferringError(f"{exc}; known objects: {self.valid_names()}") from None
        text = normal_form(obj)
        robot = (" — it is the robot: name its parts as '… of the robot', e.g. 'the center of "
                 "the gripper of the robot'") if is_robot_name(text) else ""
        raise PerceptionError(
            f"no object in this scene is called {obj!r}{robot}; known objects: {self.valid_names()}"
        )

    def _match_object(self, obj: str, *, fuzzy: bool) -> ObjectMatch | None:
        w = words_of(obj)
        text = " ".join(w)
        exact = [n for n in self._names if n.text == text]
        if len(_unique(n.obj for n in exact)) > 1:
            # a name several objects share (two black bowls, "mug" for two mugs): the choice
            # is recorded (a referring expression decides between instances at select time)
            return self._choose(exact, (), f"name {text!r}")
        for n in exact:
            return ObjectMatch(n.obj, f"name {n.text!r}" if n.part_word is None
                               else f"part name {n.text!r} → part {n.part_word!r}", n.part_word)
        # a referring expression: "black bowl next to the plate" → its head, "black bowl"
        try:
            ref = parse_referring(text, names=tuple(self._name_texts))
        except ReferringError:
            ref = None  # the rules below may still read it; match_object reports it otherwise
        if ref is not None and ref.relation is not None and ref.head and ref.head != text:
            inner = self._match_object(ref.head, fuzzy=fuzzy)
            if inner is not None:
                return replace(inner, how=f"referring {ref.text!r}: head {ref.head!r} is {inner.how} "
                               "(the instance is chosen from geometry when selected)", referring=ref)
        colours, noun = split_attributes(w)
        hits = [n for n in self._names if noun and n.noun == noun]
        rule = f"noun {noun!r}"
        if not hits:
            inside = [n for n in self._names if n.noun and contains_words(noun, n.noun)]
            if inside:
                longest = max(len(n.noun) for n in inside)
                hits = [n for n in inside if len(n.noun) == longest]
                rule = f"name {hits[0].noun!r} in {noun!r}"
        if not hits and (not noun or noun in VAGUE_NOUNS or all(x in VAGUE_NOUNS for x in noun.split())):
            if colours:
                pool = [o for o in self.objects if set(colours) <= set(o.colours)]
                rule = f"colour {' '.join(colours)!r} of a vague noun {noun or '(none)'!r}"
            else:
                pool = [o for o in self.objects if o.movable]
                rule = f"the scene's movable object for the vague noun {noun or '(none)'!r}"
            if len(pool) == 1:
                return ObjectMatch(pool[0], rule)
            return None
        if hits:
            return self._choose(hits, colours, rule)
        if not fuzzy:
            return None
        scored = [(fuzzy_score(noun or text, n.noun or n.text), n) for n in self._names]
        best = max((sc for sc, _ in scored), default=0.0)
        if best < FUZZY_MIN_SCORE:
            return None
        top = [n for sc, n in scored if sc == best]
        choice = self._choose(top, colours, f"fuzzy: {noun or text!r} ≈ {top[0].text!r} (score {best:.2f})")
        return ObjectMatch(choice.obj, choice.how, choice.part_word, fuzzy=True)

    def _choose(self, hits: list[_Name], colours: tuple[str, ...], rule: str) -> ObjectMatch:
        """One object among name hits: by colour, then the longest name, movable, scene order."""
        objs = _unique(n.obj for n in hits)
        note = ""
        if colours:
            coloured = [o for o in objs if set(colours) <= set(o.colours)]
            if coloured:
                objs = coloured
            else:
                note = f"; colour {' '.join(colours)!r} does not match (its colours: " + \
                    f"{', '.join(objs[0].colours) or 'none known'})"
        if len(objs) > 1:
            longest = max(len(n.text) for n in hits if n.obj in objs)
            objs = [o for o in objs if any(n.obj is o and len(n.text) == longest for n in hits)]
        if len(objs) > 1:
            movable = [o for o in objs if o.movable]
            objs = movable or objs
        chosen = objs[0]
        hit = next(n for n in hits if n.obj is chosen)
        ambiguous = len(_unique(n.obj for n in hits)) > 1
        if ambiguous:
            others = ", ".join(repr(n.obj.names[0]) for n in hits if n.obj is not chosen)
            note += f"; chosen over {others}"
        return ObjectMatch(chosen, rule + note, hit.part_word, fuzzy=ambiguous)

    # -------------------------------------------------------------- parts
    def _same_object(self, o: SceneObject, text: str) -> _Name | None:
        """A name of ``o`` that ``text`` is, exactly or up to colour and size words ("red
        button" of the button, "orange ball" of the basketball)."""
        if not text:
            return None
        _colours, noun = split_attributes(text.split())
        for n in self._names:
            if n.obj is o and (n.text == text or (noun and n.noun == noun)):
                return n
        return None

    def _part_labels(self, o: SceneObject, text: str, default: tuple[str, ...], *,
                     contained: bool = True) -> tuple[tuple[str, ...], str] | None:
        """Labels for part words (rules 1, 2 and, with ``contained``, 4), or None."""
        if text in o.parts:
            return o.parts[text], f"part word {text!r}"
        words = {normal_form(k): k for k in o.parts}
        if text in words:
            return o.parts[words[text]], f"part word {words[text]!r}"
        if not text or text in GENERIC_PART_WORDS:
            return default, f"generic {text or '(none)'!r} → default parts"
        same = self._same_object(o, text)
        if same is not None:
            if same.part_word is not None:
                return o.parts[same.part_word], f"part name {text!r} → part {same.part_word!r}"
            return default, f"names the object itself ({same.text!r}) → default parts"
        inside = [k for k in words if contains_words(text, k)] if contained else []
        if inside:
            k = max(inside, key=len)
            return o.parts[words[k]], f"part word {words[k]!r} in {text!r}"
        return None

    def _plain_part(self, o: SceneObject, text: str, default: tuple[str, ...]) -> tuple[tuple[str, ...], str] | None:
        """Rules 1, 2 and 4 on ``text`` without its colour and size words ("small knob" →
        "knob"), or None when there are none to drop or the rest names no part."""
        _colours, noun = split_attributes(text.split())
        if text and not noun:
            return default, f"only attribute words ({text!r}) → default parts"
        if noun == text:
            return None
        found = self._part_labels(o, noun, default)
        if found is None:
            return None
        return found[0], f"{found[1]} (attributes of {text!r} dropped)"

    def _other_object(self, o: SceneObject, text: str) -> tuple[tuple[str, ...], str, SceneObject] | None:
        """(labels, how, object) when the part phrase ``text`` of ``o`` is the name of another
        scene object, exactly or by its noun with colours choosing ("red button" of the
        yellow box → the red button), or a part name of another object ("red handle" of the
        grey box → the handle's grip); else None. Vague nouns and fuzzy matches do not count."""
        if not text:
            return None
        others = [n for n in self._names if n.obj is not o]
        hits = [n for n in others if n.text == text]
        rule = f"name {text!r}"
        colours, noun = split_attributes(text.split())
        if not hits and noun and noun not in VAGUE_NOUNS:
            hits = [n for n in others if n.noun == noun]
            rule = f"noun {noun!r}"
        if not hits and noun:
            # a part word of another object inside the phrase ("handle bar" of the safe → the
            # door's handle), longest first
            inside = [(k, x) for x in self.objects if x is not o for k in x.parts
                      if contains_words(noun, normal_form(k))]
            if inside:
                k, x = max(inside, key=lambda kx: len(kx[0]))
                return x.parts[k], f"part word {k!r} of another object {x.names[0]!r} in {text!r}", x
        if not hits:
            return None
        m = self._choose(hits, colours if hits[0].text != text else (), rule)
        labels = m.obj.parts[m.part_word] if m.part_word is not None else m.obj.default
        what = f"part {m.part_word!r} of " if m.part_word is not None else ""
        return labels, f"names {what}another object {m.obj.names[0]!r} ({m.how})", m.obj

    def _protruding(self, o: SceneObject, text: str) -> tuple[tuple[str, ...], str] | None:
        """(labels, how) when the part phrase ``text`` (attributes dropped) is a word for a
        small protruding part (:data:`~geomanip.perception.names.PROTRUDING_PART_WORDS`:
        "tab", "grip", "knob", "lever", …) and ``o`` has a handle-like part
        (:data:`~geomanip.perception.names.HANDLE_PART_WORDS`, most likely first); else None."""
        _colours, noun = split_attributes(text.split())
        said = next((w for w in (noun, *noun.split()) if w in PROTRUDING_PART_WORDS), None)
        if said is None:
            return None
        keys = {normal_form(k): k for k in o.parts}
        for word in HANDLE_PART_WORDS:
            if word in keys:
                return (o.parts[keys[word]],
                        f"protruding-part word {said!r} → the object's handle-like part {keys[word]!r}")
        return None

    def _owned(self, part: PartRef, m: ObjectMatch, text: str,
               default: tuple[str, ...]) -> Resolution | None:
        """A part phrase "X of Y" ("handle of door" of the cabinet, "head of nail" of the box):
        X resolved on what Y names — another scene object or a part name (then X is a part of
        that object), or a part word of this object (then X is a geometry, generic or part word
        on that part) — when that resolution stays on Y's object and is no fallback; else None.
        A nested "X of Y of Z" recurses through Y."""
        words = text.split()
        cut = next((i for i in range(1, len(words) - 1) if words[i] == "of"), None)
        if cut is None:
            return None
        head, owner = " ".join(words[:cut]), " ".join(words[cut + 1:])
        o = m.obj
        op = geometry_op(head)
        op = None if op == "whole" else op
        m2 = self._match_object(owner, fuzzy=False)
        if m2 is not None and (m2.obj is not o or m2.part_word is not None):
            default2 = m2.obj.parts[m2.part_word] if m2.part_word is not None else m2.obj.default
            how = f"{m.how}; part phrase {text!r}: {owner!r} is {m2.how}"
            if op is not None:
                # a geometry word X on Y ("top of red handle"): the operation on Y, even where
                # the word is also a part word of Y's object
                return Resolution(part, m2.obj.names[0], default2, op, how,
                                  f"geometry {head!r} → op {op!r} of {owner!r}", fuzzy=m.fuzzy or m2.fuzzy)
            res = self._resolve_words(part, m2, head, default2)
            if res.fallback or res.object_name != m2.obj.names[0]:
                return None
            return replace(res, object_how=how, part_how=f"{head!r} of {owner!r}: {res.part_how}")
        found = self._part_labels(o, owner, default, contained=False)
        if found is None or found[0] == default and owner in GENERIC_PART_WORDS:
            return None
        if op is not None:
            # a geometry word on a part of this object ("opening of middle stack"): the
            # operation on that part, even where the word is also a part word of the object
            return Resolution(part, o.names[0], found[0], op, m.how,
                              f"geometry {head!r} → op {op!r} of {owner!r} ({found[1]})",
                              fuzzy=m.fuzzy)
        res = self._resolve_words(part, m, head, found[0])
        if res.fallback or res.object_name != o.names[0]:
            return None
        return replace(res, part_how=f"{head!r} of {owner!r} ({found[1]}): {res.part_how}")

    def resolve_part(self, part: PartRef) -> Resolution:
        """The mapping of ``part`` onto the scene's labels (see the module docstring).

        Raises:
            PerceptionError: no object in the scene is plausibly meant by ``part.obj`` (the
                message lists the valid names), or ``part`` is a robot part.
        """
        cached = self._cache.get(part)
        if cached is not None:
            return cached
        if part.is_robot:
            raise PerceptionError(f"{part.key!r} is a robot part: its geometry comes from the gripper pose")
        lifted = self.lift_referring(part)
        if lifted != part:
            res = self.resolve_part(lifted)
            self._cache[part] = res
            return res
        m = self.match_object(part.obj)
        o = m.obj
        default = o.parts[m.part_word] if m.part_word is not None else o.default
        text = normal_form(part.part)
        res = self._resolve_words(part, m, text, default)
        log.debug("%s", res.text)
        self._cache[part] = res
        return res

    def _resolve_words(self, part: PartRef, m: ObjectMatch, text: str, default: tuple[str, ...]) -> Resolution:
        o = m.obj

        def done(labels: tuple[str, ...], op: str | None, how: str, *, fallback: bool = False,
                 fuzzy: bool = False, owner: SceneObject | None = None) -> Resolution:
            said_whole = op == "whole"
            op = None if said_whole else op
            real = o if owner is None else owner
            how_obj = m.how if owner is None else f"{m.how} → {o.names[0]!r}, whose part names another object"
            if op is None and not said_whole and labels == real.default and real.support_op and not fallback:
                op = real.support_op
                how += f"; the object as a whole is a support: op {op!r} (its top layer)"
            return Resolution(part, real.names[0], labels, op, how_obj, how, fallback, m.fuzzy or fuzzy,
                              whole=op is None and labels == real.default)

        found = self._part_labels(o, text, default, contained=False)
        if found is not None:
            return done(found[0], None, found[1])
        # 2b. "X of Y": X on what Y names ("handle of door" of the cabinet → the door's handle)
        owned = self._owned(part, m, text, default)
        if owned is not None:
            return owned
        words = text.split()
        # 3. a geometry phrase at the start, the rest ("of the handle") resolved as a part
        for n in range(len(words), 0, -1):
            op = geometry_op(" ".join(words[:n]))
            if op is None:
                continue
            rest = words[n:]
            if rest and rest[0] == "of":
                rest = rest[1:]
            sub = self._part_labels(o, " ".join(rest), default)
            if sub is not None:
                return done(sub[0], op, f"geometry {' '.join(words[:n])!r} → op {op!r} of {sub[1]}")
            break
        # 4. a part word contained in the text
        found = self._part_labels(o, text, default)
        if found is not None:
            return done(found[0], None, found[1])
        # 5. a geometry phrase anywhere, the other words resolved as a part
        for n in range(len(words), 0, -1):
            for i in range(0, len(words) - n + 1):
                phrase = " ".join(words[i:i + n])
                op = geometry_op(phrase)
                if op is None:
                    continue
                other = " ".join(w for w in words[:i] + words[i + n:] if w != "of")
                sub = (self._part_labels(o, other, default) or self._plain_part(o, other, default)
                       or self._protruding(o, other))
                if sub is not None:
                    return done(sub[0], op, f"geometry {phrase!r} → op {op!r} of {sub[1]}")
                elsewhere = self._other_object(o, other)
                if elsewhere is not None:
                    return done(elsewhere[0], op, f"geometry {phrase!r} → op {op!r} of {elsewhere[1]}",
                                owner=elsewhere[2])
                return done(default, op, f"geometry {phrase!r} → op {op!r} of the default parts "
                            f"({other!r} names no part)", fallback=True)
        # 6. the part word without colour and size words ("the small knob", "the red lever")
        plain = self._plain_part(o, text, default)
        if plain is not None:
            return done(plain[0], None, plain[1])
        # 7. the part phrase names another scene object or one of its parts ("the red button
        #    of the yellow box" = the red button; "the red handle of the grey box" = the handle)
        elsewhere = self._other_object(o, text)
        if elsewhere is not None:
            return done(elsewhere[0], None, elsewhere[1], owner=elsewhere[2])
        # 8. a part word within edit distance
        keys = {normal_form(k): k for k in o.parts}
        for k, orig in sorted(keys.items(), key=lambda kv: -len(kv[0])):
            kw = k.split()
            if len(kw) == len(words) and all(words_match(a, b) for a, b in zip(words, kw, strict=True)):
                return done(o.parts[orig], None, f"fuzzy part word {orig!r} ≈ {text!r}", fuzzy=True)
        # 8b. a word for a small protruding part ("tab", "grip", "knob", "lever") the object
        #     lacks → its handle-like part ("the green tab of the round ring" → its handle)
        nub = self._protruding(o, text)
        if nub is not None:
            return done(nub[0], None, nub[1])
        # 9. the whole object
        return done(default, None, f"unknown part word {part.part!r}: default parts (whole object)",
                    fallback=True)

    # -------------------------------------------------------------- instances
    def lift_referring(self, part: PartRef) -> PartRef:
        """``part`` with a referring expression that the program's "X of Y" reading split put
        back together: "the rim of the black bowl in the top drawer of the wooden cabinet"
        reads as part "rim of black bowl in the top drawer" of "wooden cabinet"; when a tail of
        the part words plus "of <object>" is a referring expression whose head names an object
        with look-alikes ("black bowl in the top drawer of the wooden cabinet"), that is the
        object and the words before it the part ("rim"; none: the default part). Else
        ``part`` itself (MetaWorld's scenes have no look-alikes: never changed there)."""
        try:
            if parse_referring(normal_form(part.obj), names=tuple(self._name_texts)).relation is not None:
                return part  # the object is a referring expression already
        except ReferringError:
            pass
        words = normal_form(part.part).split()
        for i in range(len(words)):
            if i > 0 and words[i - 1] != "of":
                continue
            tail = " ".join(words[i:]) + " of " + part.obj
            try:
                ref = parse_referring(tail, names=tuple(self._name_texts))
            except ReferringError:
                continue
            if ref.relation is None or not ref.relation.landmarks or " of " in f" {ref.head} ":
                continue
            head = self._match_object(ref.head, fuzzy=False)
            if head is None or len(self._instances(replace(head, referring=ref))) < 2:
                continue
            rest = " ".join(words[:max(0, i - 1)]) or DEFAULT_PART
            return PartRef(rest, tail)
        return part

    def _instances(self, m: ObjectMatch) -> list[SceneObject]:
        """The objects the matched name could mean: ``m.obj``, the objects of its category, and
        those that answer to the same head name (scene order)."""
        head = normal_form(m.referring.head) if m.referring is not None else ""
        out = [o for o in self.objects
               if o is m.obj or (m.obj.category and o.category == m.obj.category)
               or (head and head in {normal_form(n) for n in o.names})]
        return _unique(out)

    @staticmethod
    def _key(o: SceneObject) -> str:
        return o.category or o.names[0]

    def _cloud(self, o: SceneObject, obs: Observation,
               candidates: Sequence[CandidateMask]) -> np.ndarray:
        """The world cloud of every candidate showing ``o`` (its default and part labels)."""
        labels = set(o.default) | {lbl for ls in o.parts.values() for lbl in ls}
        masks = [c.mask for c in candidates if c.label in labels]
        if not masks:
            return np.zeros((0, 3))
        return backproject_observation(obs, np.logical_or.reduce(masks))

    def _landmark(self, phrase: str, obs: Observation, candidates: Sequence[CandidateMask]) -> np.ndarray:
        """The cloud of a landmark phrase: its object, the instance a nested referring
        expression chooses, or the bound instance of a look-alike."""
        m = self.match_object(phrase)
        o = m.obj
        if m.referring is not None and m.referring.relation is not None and m.referring.relation.kind != "all":
            o = self._choose_instance(m, phrase, obs, candidates)
        elif self._key(m.obj) in self._by_key and len(self._instances(m)) > 1:
            o = self._by_key[self._key(m.obj)][0]
        return self._cloud(o, obs, candidates)

    def _bind(self, phrase: str, o: SceneObject, b: Binding) -> SceneObject:
        self._by_phrase[phrase] = (o, b)
        self._by_key.setdefault(b.key, (o, b))
        self._bindings.append(b)
        log.info("%s", b.text)
        return o

    def _choose_instance(self, m: ObjectMatch, phrase: str, obs: Observation,
                         candidates: Sequence[CandidateMask]) -> SceneObject:
        """The instance a referring expression means (scored now, bound for the episode)."""
        ref = m.referring
        assert ref is not None and ref.relation is not None
        key = ref.text
        if key in self._by_phrase:
            return self._by_phrase[key][0]
        insts = self._instances(m)
        rel = ref.relation
        if len(insts) == 1:
            return self._bind(key, insts[0], Binding(key, self._key(insts[0]), insts[0].default[0],
                                                     rel.kind, warning=""))
        clouds = {o.default[0]: self._cloud(o, obs, candidates) for o in insts}
        try:
            lms = [self._landmark(lm, obs, candidates) for lm in rel.landmarks]
            support = next((o for o in self.objects if o.support_op), None)
            table = self._cloud(support, obs, candidates) if support is not None else None
            scores = score_candidates(rel, clouds, lms, T_world_camera=obs.T_world_camera,
                                      table=table if table is not None and len(table) else None)
        except PerceptionError as exc:
            first = insts[0]
            return self._bind(key, first, Binding(
                key, self._key(first), first.default[0], rel.kind,
                warning=f"could not score {ref.text!r} ({exc}); took the first instance in scene order"))
        best = scores[0]
        chosen = next(o for o in insts if o.default[0] == best.label)
        warning = ""
        margin = AMBIGUITY_MARGIN.get(rel.kind, 0.02)
        if len(scores) > 1 and scores[1].score - best.score < margin:
            warning = (f"ambiguous: {scores[1].label} scores {scores[1].score:.3f}, within "
                       f"{margin} of the best {best.score:.3f}")
        return self._bind(key, chosen, Binding(key, self._key(chosen), best.label, rel.kind, scores, warning))

    def _resolve_instance(self, part: PartRef, obs: Observation,
                          candidates: Sequence[CandidateMask]) -> tuple[tuple[str, ...], str | None, str]:
        """(labels, hint, reason) of ``part`` on the instance its object phrase means now: a
        referring expression's choice from geometry (bound for the episode), a bare name's
        bound instance, or — for objects with no look-alike — :meth:`resolve`."""
        part = self.lift_referring(part)
        m = self.match_object(part.obj)
        insts = self._instances(m)
        if m.referring is None and len(insts) <= 1:
            return self.resolve(part)
        if m.referring is not None and m.referring.relation is not None and m.referring.relation.kind == "all":
            labels: list[str] = []
            hint = None
            for o in insts:
                r = self._resolve_on(part, replace(m, obj=o))
                labels.extend(r.labels)
                hint = r.op
            return tuple(dict.fromkeys(labels)), hint, (f"{part.key!r}: {m.referring.text!r} means every "
                                                         f"instance: {', '.join(o.default[0] for o in insts)}")
        if m.referring is not None:
            o = self._choose_instance(m, part.obj, obs, candidates)
            b = self._by_phrase[m.referring.text][1]
        else:
            key = self._key(m.obj)
            phrase = normal_form(part.obj)
            if key in self._by_key:
                o, b = self._by_key[key]
            else:
                o = m.obj
                b = Binding(phrase, key, o.default[0], "", warning=(
                    f"{len(insts)} instances answer to {phrase!r} and nothing told them apart; "
                    "took the first in scene order"))
                self._bind(phrase, o, b)
        r = self._resolve_on(part, replace(m, obj=o))
        return r.labels, r.op, f"{r.text}; instance: {b.text}"

    def _resolve_on(self, part: PartRef, m: ObjectMatch) -> Resolution:
        default = m.obj.parts[m.part_word] if m.part_word is not None else m.obj.default
        return self._resolve_words(part, m, normal_form(part.part), default)

    def resolve(self, part: PartRef) -> tuple[tuple[str, ...], str | None, str]:
        """(labels, geometry hint, reason) for ``part``, without looking at an image."""
        r = self.resolve_part(part)
        return r.labels, r.op, r.text

    # -------------------------------------------------------------- selecting
    def select(self, part: PartRef, obs: Observation, candidates: Sequence[CandidateMask]) -> Selection:
        if part.is_robot:
            raise PerceptionError(f"{part.key!r} is a robot part: its geometry comes from the gripper pose")
        labels, hint, reason = self._resolve_instance(part, obs, candidates)
        chosen = [c for c in candidates if c.label in labels]
        if chosen:
            merged = union(chosen) if len(chosen) > 1 else chosen[0]
            kinds = {o.carve for o in self.objects if o.carve and set(o.default) & set(labels)}
            return Selection(merged, hint, tuple(c.segment_id for c in chosen), reason,
                             carve=kinds.pop() if len(kinds) == 1 else "")
        hidden = [p for p in self.all_parts if p.label in labels]
        if hidden:
            shape = candidates[0].mask.shape if candidates else obs.segmentation.shape
            empty = CandidateMask(hidden[0].segment_id, "+".join(p.label for p in hidden), np.zeros(shape, bool))
            return Selection(empty, hint, tuple(p.segment_id for p in hidden), reason + " (not visible)")
        visible = ", ".join(c.label for c in candidates) or "(none)"
        raise PerceptionError(
            f"{part.key!r} means the part(s) {', '.join(labels)}, but none is among the candidates of "
            f"camera {obs.camera!r}; candidate labels: {visible}"
        )


def unmappable_parts(program: TaskProgram, selector: LabelSelector) -> list[str]:
    """The parts of ``program`` that no object of the selector's scene can mean, each as
    ``"<part key>: <why, with the valid names>"`` — empty when every part maps.

    Run it when a program is accepted: a name that maps to nothing would otherwise fail only
    in the stage that perceives it. Robot parts (``… of the robot``) are never perceived and
    never listed; a part word the object does not know is not listed either (it maps to the
    whole object, recorded in the selection)."""
    out: list[str] = []
    for part in program.parts:
        if part.is_robot:
            continue
        try:
            selector.resolve_part(part)
        except PerceptionError as exc:
            out.append(f"{part.key}: {exc}")
    return out


def fallback_parts(program: TaskProgram, selector: LabelSelector) -> list[Resolution]:
    """The parts of ``program`` whose part words name nothing the object has, so the selector
    falls back to the whole object (or to a mask operation on it) — :attr:`Resolution.fallback`
    — sorted as :attr:`TaskProgram.parts`, once each. A static check counts them as "part unknown"; robot parts
    and parts no object means (:func:`unmappable_parts`) are not listed."""
    out: list[Resolution] = []
    for part in program.parts:
        if part.is_robot:
            continue
        try:
            r = selector.resolve_part(part)
        except PerceptionError:
            continue
        if r.fallback:
            out.append(r)
    return out
