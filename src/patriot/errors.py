"""The one exception type for bad input: the CLI prints its message as a single line."""


class PatriotError(Exception):
    """A problem with the user's input (file, field, argument), stated in one line.

    Raise it with a message that names the file and the field, e.g.
    ``PatriotError("cameras.json: camera 'pano_1': K must be upper-triangular")``.
    """
