"""Node names of a HUMS process (issue 29.1): one user-facing node per process, whose name and
namespace the user remaps (`--ros-args -r __node:=X -r __ns:=/heli1`), and helper nodes whose
names derive from it.

A global `__node:=X` remap renames every node of the process, so a second node (the MMAE node's
unspun input reader, the recorder's readers) would get the same name: rcl warns "Publisher
already registered" (two /rosout publishers of one name) and the graph has two nodes X with
duplicate parameter services. A helper node therefore gets a local `__node` remap, which rcl
applies before the global one, naming it after the main node's *resolved* name; it keeps the
global arguments otherwise (the namespace and every topic remap apply to it too, so its
subscriptions follow the user's remaps), has no /rosout publisher and no parameter services
(it has no parameters: the main node's are the process's).
"""

from __future__ import annotations


def child_node(parent, suffix: str):
    """A helper node named ``<parent's name><suffix>`` in the parent's namespace and context."""
    from rclpy.node import Node

    name = parent.get_name() + suffix
    return Node(name, context=parent.context, cli_args=["--ros-args", "-r", f"__node:={name}"],
                enable_rosout=False, start_parameter_services=False)


def status_prefix(node) -> str:
    """The node's name as its /diagnostics statuses carry it (the topic is absolute, shared by
    every aircraft of a domain): 'hums_mmae' in the root namespace, 'heli1/hums_mmae' in
    /heli1, the remapped name when remapped."""
    return node.get_fully_qualified_name().lstrip("/")
