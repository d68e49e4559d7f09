"""Walking shader node graphs: what feeds a socket, and finding sockets by name or identifier.

Links are followed through reroutes and muted nodes (a muted node passes its internal
link on); muted and invalid links count as unlinked, as in Cycles.
"""
from __future__ import annotations

#: Node types followed transparently when walking links upstream.
PASS_THROUGH = {"REROUTE"}

#: How many nodes a walk follows before it gives up (guards against cycles in broken trees).
MAX_WALK = 256


def upstream(socket):
    """The (node, output socket) feeding *socket*, through reroutes and muted nodes.

    Parameters
    ----------
    socket : bpy.types.NodeSocket
        An input socket.

    Returns
    -------
    (bpy.types.Node, bpy.types.NodeSocket) or (None, None)
        The first unmuted node upstream and its output; ``(None, None)`` when nothing
        feeds the socket (muted links count as unlinked; a muted node without an
        internal link for that output feeds nothing).
    """
    for _ in range(MAX_WALK):
        links = [link for link in socket.links if link.is_valid and not link.is_muted]
        if not links:
            return None, None
        link = links[0]
        node, out = link.from_node, link.from_socket
        if node.type in PASS_THROUGH:
            socket = node.inputs[0]
            continue
        if node.mute:
            passed = [il.from_socket for il in node.internal_links if il.to_socket == out]
            if not passed:
                return None, None
            socket = passed[0]
            continue
        return node, out
    return None, None


def socket_named(node, *names):
    """The first input socket of *node* called one of *names*, or None.

    Parameters
    ----------
    node : bpy.types.Node
    *names : str
        Candidate names, newest Blender's first (a Principled BSDF's "Emission Color"
        in 4.x is "Emission" in 3.x).

    Returns
    -------
    bpy.types.NodeSocket or None
    """
    for name in names:
        sock = node.inputs.get(name)
        if sock is not None:
            return sock
    return None


def socket_by_identifier(node, identifier):
    """The input socket of *node* with this identifier, or None.

    Parameters
    ----------
    node : bpy.types.Node
    identifier : str
        The socket's unique identifier (the Mix node's ``A_Color``, ``B_Color``,
        ``Factor_Float`` ..., where several inputs share a name).

    Returns
    -------
    bpy.types.NodeSocket or None
    """
    for sock in node.inputs:
        if sock.identifier == identifier:
            return sock
    return None
