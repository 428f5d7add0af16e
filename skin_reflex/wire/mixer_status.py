"""
The reflex mixer's ``~/status`` (std_msgs/String, YAML): what bounds its command now.

The mixer writes it (``status_text``) from ``core.mixer.Mixer.status()``: at least
``state`` (``still``, ``quiet``, ``reflex``, ``task``, ``stopping``...), ``why``,
``joints``, ``units`` and ``task``, on change and every second. The explorer, whose
moves are the mixer's task, reads it to say why the arm did not move (``why_still``).
Any node may publish on the topic, so the text is read with the limits of
``wire.yaml_text``, and one that is not a status says nothing.
"""

from skin_reflex.wire.yaml_text import dump_yaml_text, load_yaml_text

# the task's states that are no reason for a held arm
TASK_MOVING = (None, 'none', 'passed')


def status_text(status):
    """Return the ``~/status`` text of a status (a dict, in its order)."""
    return dump_yaml_text(status, sort_keys=False)


def why_still(text):
    """Return why the mixer holds the arm, as a ``~/status`` text says ('' if it is none)."""
    try:
        said = load_yaml_text(text, "the reflex mixer's status")
    except ValueError:
        return ''
    if not isinstance(said, dict):
        return ''
    why = f'{said.get("state")}' + (f': {said["why"]}' if said.get('why') else '')
    if said.get('task') not in TASK_MOVING:
        why += f'; the task {said["task"]}'
    return why
