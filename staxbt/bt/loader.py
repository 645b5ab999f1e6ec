"""The XML loader: a BehaviorTree.CPP v4 file becomes a py_trees tree, or a clear error.

A tree file looks like this (the format Groot2 edits)::

    <root BTCPP_format="4" main_tree_to_execute="Main">
      <BehaviorTree ID="Main">
        <Sequence>
          <SetBlackboard output_key="goal" value="shelf"/>
          <SubTree ID="Reach" target="{goal}"/>
        </Sequence>
      </BehaviorTree>
      <BehaviorTree ID="Reach"> ... </BehaviorTree>
      <TreeNodesModel> ... </TreeNodesModel>   <!-- ignored on load -->
    </root>

Loading runs in three passes, and every problem found is reported before the first tick as
``FILE:LINE: what is wrong — what to do`` (:class:`TreeLoadError`):

1. the document: well-formed XML, ``<root BTCPP_format="4">``, unique tree IDs, a main tree,
   one root node per tree, no SubTree cycles;
2. every node of every tree: a registered type (with the closest name suggested), known ports,
   required ports present, literals of the right type, ``{key}`` references where only a
   blackboard entry makes sense, the right number of children;
3. the instance, from the main tree down: blackboard keys resolved through SubTree scopes,
   the ports sharing one key agreeing on its type, SubTree literals fitting the ports that
   read them.

**Blackboard scopes.** As in BT.CPP, each SubTree instance has its own blackboard: a key
used inside it is private (py_trees key ``/<ns>/<instance>/key``) unless the ``<SubTree>``
remaps it (``inner="{outer}"``) or says ``_autoremap="true"``, which shares every key not
starting with ``_`` with the parent. A literal on the ``<SubTree>`` (``speed="0.5"``) is written
into the subtree's own blackboard as a string, and ``{@key}`` names the root blackboard.

Holds: :class:`TreeLoadError`, :class:`NodeSource`, :class:`LoadedTree`, :func:`load_tree`,
:class:`TreeAnalysis`, :func:`analyse_tree`, :func:`check_tree`, :func:`parse_xml`
(expat, which keeps line numbers) and the element readers :func:`element_type`,
:func:`port_attributes` and :func:`condition_scripts` (the .btlog writer reads elements too).
"""

from __future__ import annotations

import re
import uuid
from collections import Counter
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from difflib import get_close_matches
from pathlib import Path
from types import MappingProxyType
from xml.parsers import expat

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import Access

from staxbt.bt.decorators import SubTree
from staxbt.bt.ports import (
    PORT_NAME_PATTERN,
    RESERVED_ATTRIBUTES,
    Binding,
    KeyRef,
    Literal,
    Port,
    PortValueError,
    bind_attributes,
    check_key,
    parse_bool,
    parse_reference,
)
from staxbt.bt.registry import NodeModel, NodeRegistry
from staxbt.bt.script import Program, ScriptSyntaxError, parse_script
from staxbt.bt.scripting import CONDITION_ATTRIBUTES, Scripted, ScriptScope, attach_conditions
from staxbt.config import LIMITS

FORMAT_VERSION = "4"
# BT.CPP's explicit notation, <Action ID="Grasp"/>, names the type in the ID attribute.
EXPLICIT_TAGS = frozenset({"Action", "Condition", "Control", "Decorator"})
SUBTREE_OWN_ATTRIBUTES = frozenset({"ID", "name", "_autoremap"}) | CONDITION_ATTRIBUTES
TEXT_LABEL = "<string>"


class TreeLoadError(Exception):
    """One problem with a tree file: ``FILE:LINE: what is wrong — what to do``."""

    def __init__(self, file: str, line: int | None, problem: str, fix: str) -> None:
        where = f"{file}:{line}" if line is not None else file
        super().__init__(f"{where}: {problem} — {fix}")
        self.file = file
        self.line = line
        self.problem = problem
        self.fix = fix


# ---------------------------------------------------------------------------------------------
# XML with line numbers.


@dataclass
class XmlElement:
    """An XML element with the line its start tag begins on."""

    tag: str
    attrs: dict[str, str]
    line: int
    children: list[XmlElement] = field(default_factory=list)


def parse_xml(data: str | bytes, file: str = TEXT_LABEL) -> XmlElement:
    """Parse XML keeping each element's line; raises :class:`TreeLoadError` if malformed."""
    parser = expat.ParserCreate()
    stack: list[XmlElement] = []
    roots: list[XmlElement] = []

    count = 0

    def start(tag: str, attrs: dict[str, str]) -> None:
        nonlocal count
        count += 1
        line = parser.CurrentLineNumber
        if len(stack) >= LIMITS.tree_depth:
            raise TreeLoadError(file, line, f"elements nest deeper than {LIMITS.tree_depth}",
                                "flatten the tree, or split it into SubTrees")
        if count > LIMITS.tree_nodes:
            raise TreeLoadError(file, line, f"more than {LIMITS.tree_nodes} elements",
                                "a tree this large is not a task's logic; split it or use loops")
        element = XmlElement(tag, dict(attrs), line)
        (stack[-1].children if stack else roots).append(element)
        stack.append(element)

    def end(_tag: str) -> None:
        stack.pop()

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        parser.Parse(data, True)
    except expat.ExpatError as error:
        raise TreeLoadError(file, error.lineno,
                            f"malformed XML: {expat.ErrorString(error.code)} "
                            f"(column {error.offset + 1})",
                            "fix the XML syntax at this line") from None
    return roots[0]


# ---------------------------------------------------------------------------------------------
# Results.


@dataclass(frozen=True)
class NodeSource:
    """Where a behaviour came from: file, line, tree, and its path of node names."""

    file: str
    line: int
    path: str
    tree_id: str
    node_type: str

    def __str__(self) -> str:
        return f"{self.node_type} '{self.path}' at {self.file}:{self.line}"


@dataclass
class LoadedTree:
    """A loaded tree: the py_trees root, its tree wrapper, and each node's XML source."""

    root: Behaviour
    tree: py_trees.trees.BehaviourTree
    main_tree_id: str
    file: str
    sources: Mapping[uuid.UUID, NodeSource]
    blackboard_seeds: Mapping[str, str]
    warnings: tuple[str, ...] = ()
    xml: str = ""  # the source text, as loaded

    def source_of(self, behaviour: Behaviour) -> NodeSource:
        """The XML source of a behaviour of this tree; raises KeyError for a stranger."""
        return self.sources[behaviour.id]

    def find(self, name: str) -> list[Behaviour]:
        """Every behaviour with this name, in tree order."""
        return [node for node in self.root.iterate() if node.name == name]


# ---------------------------------------------------------------------------------------------
# Reading and pass 1: the document.


@dataclass
class _Document:
    file: str
    root: XmlElement
    trees: dict[str, XmlElement]
    main_id: str | None


def _read(source: str | Path) -> tuple[str, str | bytes]:
    if isinstance(source, str) and source.lstrip().startswith("<"):
        return TEXT_LABEL, source
    path = Path(source)
    try:
        if path.stat().st_size > LIMITS.tree_file_bytes:
            raise TreeLoadError(str(path), None, f"the file is larger than a tree may be "
                                f"({LIMITS.tree_file_bytes // 2**20} MiB)",
                                "a tree this large is not a task's logic; split it")
        return str(path), path.read_bytes()
    except OSError as error:
        raise TreeLoadError(str(path), None, f"cannot read the tree file ({error.strerror})",
                            "check the path") from None


def _read_document(file: str, root: XmlElement, problems: list[TreeLoadError]) -> _Document:
    if root.tag != "root":
        raise TreeLoadError(file, root.line, f"the top element is <{root.tag}>, not <root>",
                            'wrap the trees in <root BTCPP_format="4">')
    version = root.attrs.get("BTCPP_format")
    if version is None:
        raise TreeLoadError(file, root.line, "<root> has no BTCPP_format attribute",
                            'add BTCPP_format="4" (staxbt reads BehaviorTree.CPP v4 files)')
    if version != FORMAT_VERSION:
        raise TreeLoadError(file, root.line, f'BTCPP_format="{version}" is not supported',
                            'convert the file to the v4 format (Groot2 can) and set '
                            'BTCPP_format="4"')
    trees = _collect_trees(file, root, problems)
    return _Document(file, root, trees, _main_tree(file, root, trees, problems))


def _collect_trees(file: str, root: XmlElement,
                   problems: list[TreeLoadError]) -> dict[str, XmlElement]:
    trees: dict[str, XmlElement] = {}
    for element in root.children:
        if element.tag == "TreeNodesModel":
            continue  # Groot2's palette; the registry is the source of truth
        if element.tag != "BehaviorTree":
            problems.append(TreeLoadError(
                file, element.line, f"<{element.tag}> is not allowed under <root>",
                "keep only <BehaviorTree> and <TreeNodesModel> elements (includes are not "
                "supported: copy the tree into this file)"))
            continue
        tree_id = element.attrs.get("ID")
        if not tree_id:
            problems.append(TreeLoadError(file, element.line, "<BehaviorTree> has no ID",
                                          'name it: <BehaviorTree ID="...">'))
        elif tree_id in trees:
            problems.append(TreeLoadError(
                file, element.line,
                f"BehaviorTree ID '{tree_id}' is already used at line {trees[tree_id].line}",
                "give each BehaviorTree a unique ID"))
        else:
            trees[tree_id] = element
        if len(element.children) != 1:
            problems.append(TreeLoadError(
                file, element.line,
                f"BehaviorTree '{tree_id}' has {len(element.children)} root nodes, not one",
                "put exactly one node (e.g. a <Sequence>) directly inside <BehaviorTree>"))
    return trees


def _main_tree(file: str, root: XmlElement, trees: dict[str, XmlElement],
               problems: list[TreeLoadError]) -> str | None:
    main_id = root.attrs.get("main_tree_to_execute")
    if main_id is None:
        if len(trees) == 1:
            return next(iter(trees))
        what = "no <BehaviorTree>" if not trees else f"{len(trees)} trees"
        problems.append(TreeLoadError(file, root.line,
                                      f"<root> has {what} and no main_tree_to_execute",
                                      'add main_tree_to_execute="ID of the tree to run"'))
        return None
    if main_id not in trees:
        problems.append(TreeLoadError(file, root.line,
                                      f"main_tree_to_execute names '{main_id}', which is not a "
                                      "BehaviorTree of this file",
                                      _did_you_mean(main_id, list(trees), "tree")))
        return None
    return main_id


def _did_you_mean(name: str, known: list[str], what: str) -> str:
    close = get_close_matches(name, known, n=1)
    if close:
        return f"did you mean '{close[0]}'?"
    return f"known {what}s: {', '.join(sorted(known))}" if known else f"define the {what}"


def _walk(element: XmlElement) -> Iterator[XmlElement]:
    yield element
    for child in element.children:
        yield from _walk(child)


def _check_cycles(doc: _Document, problems: list[TreeLoadError]) -> None:
    calls = {tree_id: [(e.attrs["ID"], e.line) for e in _walk(tree)
                       if e.tag == "SubTree" and e.attrs.get("ID") in doc.trees]
             for tree_id, tree in doc.trees.items()}
    done: set[str] = set()
    reported: set[frozenset[str]] = set()

    def visit(tree_id: str, stack: list[str]) -> None:
        stack.append(tree_id)
        for target, line in calls[tree_id]:
            if target in stack:
                cycle = [*stack[stack.index(target):], target]
                if frozenset(cycle) not in reported:
                    reported.add(frozenset(cycle))
                    problems.append(TreeLoadError(
                        doc.file, line, f"SubTree cycle: {' -> '.join(cycle)}",
                        f"a tree cannot contain itself; remove this <SubTree ID=\"{target}\"> "
                        "or break the loop"))
            elif target not in done:
                visit(target, stack)
        stack.pop()
        done.add(tree_id)

    for tree_id in doc.trees:
        if tree_id not in done:
            visit(tree_id, [])


# ---------------------------------------------------------------------------------------------
# Pass 2: every node, out of context.


def element_type(element: XmlElement) -> str:
    """The node type an element names (``<Action ID="Grasp"/>`` names Grasp)."""
    if element.tag in EXPLICIT_TAGS and "ID" in element.attrs:
        return element.attrs["ID"]
    return element.tag


def port_attributes(element: XmlElement) -> dict[str, str]:
    """An element's attributes that bind ports (not ``name``, ``ID`` or a condition script)."""
    return {k: v for k, v in element.attrs.items()
            if k not in RESERVED_ATTRIBUTES and k not in CONDITION_ATTRIBUTES}


def condition_scripts(element: XmlElement) -> dict[str, str]:
    """An element's pre/post-condition scripts, by attribute."""
    return {k: v for k, v in element.attrs.items() if k in CONDITION_ATTRIBUTES}


def _script_problem(element: XmlElement, attribute: str, text: str,
                    error: ScriptSyntaxError) -> tuple[str, str]:
    """(problem, fix) for a script that does not parse."""
    return (f"<{element_type(element)}> {attribute}=\"{text}\": script error at column "
            f"{error.column}: {error.problem}",
            "fix the script (trees/README.md, 'Scripting', has the language)")


class _NodeChecker:
    """Checks each node element against the registry; collects problems and warnings."""

    def __init__(self, registry: NodeRegistry, doc: _Document, problems: list[TreeLoadError],
                 warnings: list[str]) -> None:
        self.registry = registry
        self.doc = doc
        self.problems = problems
        self.warnings = warnings

    def check_all(self) -> None:
        for tree in self.doc.trees.values():
            for element in tree.children:
                for node in _walk(element):
                    self._check(node)

    def _problem(self, element: XmlElement, problem: str, fix: str) -> None:
        self.problems.append(TreeLoadError(self.doc.file, element.line, problem, fix))

    def _check(self, element: XmlElement) -> None:
        for attribute, text in condition_scripts(element).items():
            self._check_script(element, attribute, text)
        if element.tag == "SubTree":
            self._check_subtree(element)
        elif element.tag == "SubTreePlus":
            self._problem(element, "<SubTreePlus> is BehaviorTree.CPP v3 syntax",
                          'use <SubTree ID="..." _autoremap="true"> instead')
        else:
            self._check_node(element)

    def _check_node(self, element: XmlElement) -> None:
        type_name = element_type(element)
        if type_name not in self.registry:
            close = self.registry.closest(type_name)
            fix = f"did you mean <{close}>?" if close else "register the node type or fix the tag"
            self._problem(element, f"unknown node type <{type_name}>", fix)
            return
        new_name = self.registry.deprecation(type_name)
        if new_name is not None:
            self.warnings.append(f"{self.doc.file}:{element.line}: <{type_name}> is deprecated "
                                 f"— use <{new_name}>")
        model = self.registry.get(type_name)
        if self._check_children(element, type_name, model):
            self._check_ports(element, type_name, model)

    def _check_script(self, element: XmlElement, attribute: str, text: str) -> None:
        try:
            parse_script(text)
        except ScriptSyntaxError as error:
            self._problem(element, *_script_problem(element, attribute, text, error))

    def _check_children(self, element: XmlElement, type_name: str, model: NodeModel) -> bool:
        low, high = model.child_range
        count = len(element.children)
        if low <= count and (high is None or count <= high):
            return True
        kind = model.kind.value
        if high == 0:
            self._problem(element, f"{kind} <{type_name}> cannot have children, but has {count}",
                          "move the children under a control node")
        elif low == high:
            noun = "child" if low == 1 else "children"
            self._problem(element, f"{kind} <{type_name}> needs exactly {low} {noun}, but has "
                          f"{count}", f"give it exactly {low} {noun}"
                          + (" (wrap several in a <Sequence>)" if low == 1 else ""))
        else:
            self._problem(element, f"{kind} <{type_name}> needs at least {low} child, but has "
                          f"{count}", "add a child node or remove the control node")
        return False

    def _check_ports(self, element: XmlElement, type_name: str, model: NodeModel) -> None:
        try:
            bindings = bind_attributes(type_name, model.ports, port_attributes(element),
                                       lambda key: key)
        except PortValueError as error:
            self._problem(element, error.problem, error.fix)
            return
        literals = {name: b.value for name, b in bindings.items() if isinstance(b, Literal)}
        for port in getattr(model.node_class, "SCRIPT_PORTS", ()):
            if port in literals:
                self._check_script(element, port, literals[port])
        complaint = model.node_class.check_config(literals, len(element.children))
        if complaint is not None:
            self._problem(element, *complaint)

    def _check_subtree(self, element: XmlElement) -> None:
        target = element.attrs.get("ID")
        if not target:
            self._problem(element, "<SubTree> has no ID", 'say which tree: <SubTree ID="...">')
        elif target not in self.doc.trees:
            self._problem(element, f"<SubTree> refers to '{target}', which is not a "
                          "BehaviorTree of this file",
                          _did_you_mean(target, list(self.doc.trees), "tree"))
        if element.children:
            self._problem(element, "<SubTree> cannot have children",
                          "put the nodes in the referenced BehaviorTree instead")
        autoremap = element.attrs.get("_autoremap", "false")
        if parse_bool(autoremap) is None:
            self._problem(element, f'_autoremap="{autoremap}" is not true or false',
                          'write _autoremap="true" or _autoremap="false"')
        for attribute, value in element.attrs.items():
            if attribute not in SUBTREE_OWN_ATTRIBUTES:
                self._check_remap(element, attribute, value)

    def _check_remap(self, element: XmlElement, attribute: str, value: str) -> None:
        if not PORT_NAME_PATTERN.fullmatch(attribute):
            self._problem(element, f"'{attribute}' is not a valid SubTree port name",
                          "use letters, digits and underscores, starting with a letter")
            return
        key = parse_reference(value, attribute)
        if key is not None:
            try:
                check_key(key, value)
            except PortValueError as error:
                self._problem(element, error.problem, error.fix)


# ---------------------------------------------------------------------------------------------
# Pass 3: the instance, with blackboard scopes.


def _join(namespace: str, key: str) -> str:
    return f"{namespace.rstrip('/')}/{key}"


@dataclass
class _Scope:
    """The blackboard of one tree instance: its namespace and how keys reach the parent."""

    namespace: str
    root_namespace: str
    parent: _Scope | None = None
    remaps: dict[str, str] = field(default_factory=dict)
    autoremap: bool = False
    local: set[str] = field(default_factory=set)

    def resolve(self, key: str) -> str:
        """The absolute py_trees key that ``{key}`` names in this scope (BT.CPP's lookup)."""
        if key.startswith("@"):
            return _join(self.root_namespace, key[1:])
        if key in self.local:
            return _join(self.namespace, key)
        if key in self.remaps:
            return self.remaps[key]
        if self.autoremap and self.parent is not None and not key.startswith("_"):
            return self.parent.resolve(key)
        return _join(self.namespace, key)


@dataclass
class _Spec:
    """A node to build: everything the factory needs, and where it came from."""

    type_name: str
    name: str
    line: int
    path: str
    tree_id: str
    bindings: dict[str, Binding]
    children: list[_Spec]
    conditions: dict[str, Program] = field(default_factory=dict)
    resolve: Callable[[str], str] | None = None  # the scope's, for the node's scripts


@dataclass
class _Use:
    port: Port
    line: int
    type_name: str


def _parsed_conditions(element: XmlElement) -> dict[str, Program]:
    # Pass 2 reported every script that does not parse, so these parse.
    return {k: parse_script(v) for k, v in condition_scripts(element).items()}


def _segment(element: XmlElement) -> str:
    if "name" in element.attrs:
        return element.attrs["name"]
    return element.attrs.get("ID", element.tag) if element.tag == "SubTree" else element.tag


def _child_paths(path: str, children: list[XmlElement]) -> list[str]:
    segments = [_segment(child) for child in children]
    repeated = Counter(segments)
    return [f"{path}/{segment}" + (f"[{index}]" if repeated[segment] > 1 else "")
            for index, segment in enumerate(segments)]


class _Planner:
    """Resolves the main tree into :class:`_Spec` nodes, checking key types on the way."""

    def __init__(self, registry: NodeRegistry, doc: _Document, blackboard_root: str,
                 problems: list[TreeLoadError]) -> None:
        self.registry = registry
        self.doc = doc
        self.blackboard_root = blackboard_root
        self.problems = problems
        self.uses: dict[str, list[_Use]] = {}
        self.seeds: dict[str, tuple[str, int]] = {}
        self._namespaces: set[str] = set()
        self._expanded = 0  # nodes planned, SubTrees expanded: a few lines can mean millions

    def plan(self) -> _Spec:
        assert self.doc.main_id is not None  # pass 1 reported a missing main tree
        scope = _Scope(self.blackboard_root, self.blackboard_root)
        tree = self.doc.trees[self.doc.main_id]
        root_path = _child_paths(self.doc.main_id, tree.children)[0]
        spec = self._node(tree.children[0], scope, root_path, self.doc.main_id)
        self._check_key_types()
        self._check_seeds()
        return spec

    def _node(self, element: XmlElement, scope: _Scope, path: str, tree_id: str) -> _Spec:
        self._expanded += 1
        if self._expanded > LIMITS.tree_nodes:
            raise TreeLoadError(self.doc.file, element.line, f"the SubTrees expand to more "
                                f"than {LIMITS.tree_nodes} nodes",
                                "use fewer SubTree instances of large trees, or loops")
        if element.tag == "SubTree":
            return self._subtree(element, scope, path, tree_id)
        type_name = element_type(element)
        model = self.registry.get(type_name)
        bindings = bind_attributes(model.name, model.ports, port_attributes(element),
                                   scope.resolve)
        for port in model.ports:
            binding = bindings[port.name]
            if isinstance(binding, KeyRef):
                self.uses.setdefault(binding.key, []).append(
                    _Use(port, element.line, model.name))
        children = [self._node(child, scope, child_path, tree_id) for child, child_path
                    in zip(element.children, _child_paths(path, element.children), strict=True)]
        return _Spec(model.name, element.attrs.get("name", type_name), element.line, path,
                     tree_id, bindings, children, _parsed_conditions(element), scope.resolve)

    def _subtree(self, element: XmlElement, scope: _Scope, path: str, tree_id: str) -> _Spec:
        target = element.attrs["ID"]
        namespace = self._new_namespace(scope.namespace, _segment(element))
        autoremap = bool(parse_bool(element.attrs.get("_autoremap", "false")))
        inner = _Scope(namespace, scope.root_namespace, scope, autoremap=autoremap)
        for attribute, value in element.attrs.items():
            if attribute in SUBTREE_OWN_ATTRIBUTES:
                continue
            key = parse_reference(value, attribute)
            if key is not None:
                inner.remaps[attribute] = scope.resolve(key)
            else:
                # BT.CPP writes the literal into the subtree's own blackboard, as a string.
                inner.local.add(attribute)
                self.seeds[_join(namespace, attribute)] = (value, element.line)
        tree = self.doc.trees[target]
        child = self._node(tree.children[0], inner, _child_paths(path, tree.children)[0], target)
        # The SubTree node itself lives in the parent's scope, and so do its conditions.
        return _Spec("SubTree", _segment(element), element.line, path, tree_id, {}, [child],
                     _parsed_conditions(element), scope.resolve)

    def _new_namespace(self, parent: str, label: str) -> str:
        base = _join(parent, re.sub(r"[^A-Za-z0-9_]", "_", label))
        namespace, count = base, 1
        while namespace in self._namespaces:
            count += 1
            namespace = f"{base}_{count}"
        self._namespaces.add(namespace)
        return namespace

    def _problem(self, line: int, problem: str, fix: str) -> None:
        self.problems.append(TreeLoadError(self.doc.file, line, problem, fix))

    def _check_key_types(self) -> None:
        for key, uses in self.uses.items():
            typed = [use for use in uses if use.port.type != "any"]
            for use in typed[1:]:
                first = typed[0]
                if use.port.type != first.port.type:
                    self._problem(
                        use.line,
                        f"blackboard key {key} holds {first.port.type} for <{first.type_name}> "
                        f"port '{first.port.name}' (line {first.line}) but <{use.type_name}> "
                        f"port '{use.port.name}' uses it as {use.port.type}",
                        "connect ports of the same type to a key, or use another key")
                    break

    def _check_seeds(self) -> None:
        for key, (value, line) in self.seeds.items():
            for use in self.uses.get(key, []):
                port = use.port
                where = f"<{use.type_name}> port '{port.name}' (line {use.line})"
                if port.is_blackboard_type:
                    self._problem(line, f"<SubTree> passes the literal {value!r} where {where} "
                                  f"needs a {port.type}",
                                  "pass a blackboard reference such as {key} instead")
                elif port.reads and port.type not in ("str", "any"):
                    try:
                        port.parse_literal(value)
                    except PortValueError as error:
                        self._problem(line, f"<SubTree> passes {value!r} to {where}: "
                                      f"{error.problem}", error.fix)


# ---------------------------------------------------------------------------------------------
# Entry points.


@dataclass
class TreeAnalysis:
    """What checking a tree file found: its problems (sorted by line) and warnings."""

    file: str
    problems: list[TreeLoadError] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    main_tree_id: str | None = None
    tree_ids: tuple[str, ...] = ()
    xml: str = ""  # the file's text, as read

    @property
    def ok(self) -> bool:
        """Whether the file can be loaded."""
        return not self.problems


@dataclass
class _Plan:
    root: _Spec
    seeds: dict[str, str]


def _analyse(source: str | Path, registry: NodeRegistry,
             blackboard_root: str) -> tuple[TreeAnalysis, _Plan | None]:
    if not blackboard_root.startswith("/"):
        raise ValueError(f"blackboard_root must be absolute, got {blackboard_root!r}")
    is_text = isinstance(source, str) and source.lstrip().startswith("<")
    analysis = TreeAnalysis(TEXT_LABEL if is_text else str(source))
    try:
        analysis.file, data = _read(source)
        analysis.xml = data if isinstance(data, str) else data.decode("utf-8", "replace")
        doc = _read_document(analysis.file, parse_xml(data, analysis.file), analysis.problems)
    except TreeLoadError as error:
        analysis.problems.append(error)
        return analysis, None
    analysis.main_tree_id, analysis.tree_ids = doc.main_id, tuple(doc.trees)
    plan = None
    try:
        _NodeChecker(registry, doc, analysis.problems, analysis.warnings).check_all()
        _check_cycles(doc, analysis.problems)
        if not analysis.problems:
            planner = _Planner(registry, doc, blackboard_root, analysis.problems)
            root = planner.plan()
            plan = _Plan(root, {key: value for key, (value, _line) in planner.seeds.items()})
    except TreeLoadError as error:
        analysis.problems.append(error)
        plan = None
    except RecursionError:
        analysis.problems.append(TreeLoadError(
            analysis.file, None, "SubTrees nest too deeply (a chain of SubTrees within "
            "SubTrees)", f"keep the nesting, SubTrees included, under {LIMITS.tree_depth}"))
        plan = None
    analysis.problems = _unique_sorted(analysis.problems)
    return analysis, plan


def _unique_sorted(problems: list[TreeLoadError]) -> list[TreeLoadError]:
    unique = list({str(problem): problem for problem in problems}.values())
    return sorted(unique, key=lambda problem: problem.line or 0)


def analyse_tree(source: str | Path, registry: NodeRegistry) -> TreeAnalysis:
    """Check a tree file (path or XML text) without building it; problems and warnings."""
    return _analyse(source, registry, "/")[0]


def check_tree(source: str | Path, registry: NodeRegistry) -> list[TreeLoadError]:
    """Every problem of a tree file (path or XML text), without building it; [] if valid."""
    return analyse_tree(source, registry).problems


def load_tree(source: str | Path, registry: NodeRegistry, *,
              blackboard_root: str = "/") -> LoadedTree:
    """Load a BehaviorTree.CPP v4 file (path or XML text) into py_trees behaviours.

    Args:
        source: a file path, or the XML itself (a string starting with ``<``).
        registry: the node types the file may use.
        blackboard_root: py_trees namespace of the main tree's blackboard; subtree scopes
            nest below it.

    Raises:
        TreeLoadError: the first problem, by line, when the file is not valid.
    """
    analysis, plan = _analyse(source, registry, blackboard_root)
    if analysis.problems:
        raise analysis.problems[0]
    assert plan is not None and analysis.main_tree_id is not None  # no problems: planned
    sources: dict[uuid.UUID, NodeSource] = {}
    root = _build(plan.root, registry, analysis.file, sources)
    _write_seeds(plan.seeds)
    return LoadedTree(root, py_trees.trees.BehaviourTree(root), analysis.main_tree_id,
                      analysis.file, MappingProxyType(sources), MappingProxyType(plan.seeds),
                      tuple(analysis.warnings), analysis.xml)


def _build(spec: _Spec, registry: NodeRegistry, file: str,
           sources: dict[uuid.UUID, NodeSource]) -> Behaviour:
    children = [_build(child, registry, file, sources) for child in spec.children]
    node = _create(spec, registry, file, children)
    if spec.resolve is not None and (spec.conditions or isinstance(node, Scripted)):
        scope = ScriptScope(spec.resolve, MappingProxyType(dict(registry.enums)),
                            f"{file}:{spec.line}")
        if isinstance(node, Scripted):
            node.bind_scripts(scope)
        if spec.conditions:
            attach_conditions(node, spec.conditions, scope)
    sources[node.id] = NodeSource(file, spec.line, spec.path, spec.tree_id, spec.type_name)
    return node


def _create(spec: _Spec, registry: NodeRegistry, file: str,
            children: list[Behaviour]) -> Behaviour:
    node: Behaviour
    try:
        if spec.type_name == "SubTree":
            node = SubTree(spec.name, children[0], tree_id=spec.children[0].tree_id)
        else:
            node = registry.create(spec.type_name, spec.name, spec.bindings, children)
    except Exception as error:  # a node's own constructor: report it like any load problem
        raise TreeLoadError(file, spec.line, f"building <{spec.type_name}> failed: {error}",
                            "fix the node's registration arguments or its constructor") from error
    return node


def _write_seeds(seeds: Mapping[str, str]) -> None:
    if not seeds:
        return
    client = py_trees.blackboard.Client(name="staxbt.bt.loader")
    for key, value in seeds.items():
        client.register_key(key=key, access=Access.WRITE)
        client.set(key, value)
