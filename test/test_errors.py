"""One exception module: every error class is defined in sdc_guidance.errors, still importable
from where it was defined before, derives from SdcGuidanceError, keeps its builtin base, and the
bad-input ones are UsageErrors (exit code 2)."""
import importlib
import inspect
import re
from pathlib import Path

import pytest

from sdc_guidance import errors

#: old home -> class names defined there before sdc_guidance.errors existed, with the builtin
#: base each had (``except ValueError`` and the like must keep catching them).
OLD_HOMES = {
    'sdc_guidance.bag.message_definitions': {'MessageDefinitionNotFoundError': LookupError},
    'sdc_guidance.bag.playback': {'PlaybackError': ValueError},
    'sdc_guidance.bag.checks': {'BagInputError': ValueError},
    'sdc_guidance.app.campaign.config': {'CampaignConfigError': ValueError},
    'sdc_guidance.app.campaign.engine': {'SchedulerConnectionError': ConnectionError},
    'sdc_guidance.app.launcher': {'RunFailedError': RuntimeError},
    'sdc_guidance.app.domain': {'DomainError': RuntimeError,
                                'ForeignPublisherError': RuntimeError},
    'sdc_guidance.app.rerun': {'RerunError': RuntimeError},
    'sdc_guidance.policy.table': {'PolicyTableError': ValueError},
    'sdc_guidance.nodes.parameters': {'ParameterError': ValueError},
    'sdc_guidance.nodes.recorder': {'RecorderConfigError': ValueError},
    'sdc_guidance.mca.solver': {'ConvergenceError': RuntimeError},
    'sdc_guidance.mca.first_exit': {'ImproperProblemError': RuntimeError},
    'sdc_guidance.bag.reader': {'TruncatedBagWarning': UserWarning},
    'sdc_guidance.policy.background': {'SolveFailed': RuntimeError},
}

#: bad input from the user: the CLI answers them with one line and exit code 2
USAGE = {'ParameterError', 'BagInputError', 'PlaybackError', 'CampaignConfigError',
         'PolicyTableError', 'RecorderConfigError'}

OLD = [(module, name, base) for module, names in OLD_HOMES.items()
       for name, base in names.items()]


@pytest.mark.parametrize('module, name, base', OLD)
def test_the_old_import_path_gives_the_class_of_errors(module, name, base):
    cls = getattr(importlib.import_module(module), name)
    assert cls is getattr(errors, name)
    assert issubclass(cls, errors.SdcGuidanceError)
    assert issubclass(cls, base)
    assert issubclass(cls, errors.UsageError) == (name in USAGE)


def test_every_class_of_the_module_is_listed_and_derives_from_the_base():
    classes = {name for name, obj in vars(errors).items()
               if inspect.isclass(obj) and issubclass(obj, BaseException)}
    assert classes == set(errors.__all__) - {'USAGE_EXIT_CODE', 'CORRUPT_BAG_EXIT_CODE'}
    assert classes == {name for _, name, _ in OLD} | {
        'SdcGuidanceError', 'UsageError', 'NodeStartError',
        # issue 21: corrupt bags
        'NotMcapError', 'CorruptBagError', 'UnreadableRecordError', 'BagWarning',
        'CorruptBagWarning'}
    for name in classes:
        assert issubclass(getattr(errors, name), errors.SdcGuidanceError)


def test_no_other_module_defines_an_exception_class():
    """A class defined (not re-exported) outside errors.py would split the hierarchy again."""
    package = Path(errors.__file__).parent
    pattern = re.compile(r'^\s*class (\w+)\(([^)]*)\)', re.M)
    found = []
    for path in package.rglob('*.py'):
        if path.name == 'errors.py' and path.parent == package:
            continue
        for name, bases in pattern.findall(path.read_text()):
            if re.search(r'Error|Exception', bases):
                found.append(f'{path.relative_to(package)}: {name}({bases})')
    assert not found


def test_usage_errors_are_caught_as_before():
    with pytest.raises(ValueError):
        raise errors.BagInputError('no bag')
    with pytest.raises(errors.UsageError):
        raise errors.ParameterError("parameter 'speed' must be a finite number")
    with pytest.raises(errors.ConvergenceError):
        raise errors.ImproperProblemError('V is infinite')
