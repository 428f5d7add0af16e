"""Reading the project's YAML files (maps, poses, touch scripts) with one kind of error."""

import yaml


def read_yaml_file(path, what, error=ValueError):
    """Return the content of a YAML file, or raise ``error`` saying what it is and why not."""
    try:
        with open(path, encoding='utf-8') as stream:
            return yaml.safe_load(stream)
    except OSError as err:
        raise error(f'cannot read {what} {path}: {err.strerror}') from None
    except yaml.YAMLError as err:
        raise error(f'{what} {path} is not valid YAML (truncated or damaged?): {err}') \
            from None
