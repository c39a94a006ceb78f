"""The one parameter layer of the nodes: specs, declaration, coercion, validation.

Every node (planner, tracker, sim_robot, recorder) lists its parameters as
:class:`ParameterSpec` s and declares them with :func:`declare_parameters`, which

* declares each with a :class:`~rcl_interfaces.msg.ParameterDescriptor` (description,
  ``additional_constraints``, ``read_only``, ``dynamic_typing`` and, where the spec has a
  ``range``, an ``IntegerRange`` / ``FloatingPointRange``, so ``ros2 param describe`` shows
  it and rclpy refuses a value outside before the callbacks run);
* validates the start-up values (each spec's ``validate`` and the node's whole-settings
  ``check``): an invalid one raises :class:`ParameterError` naming the parameter, which
  :func:`og_planner.ros.node_runner.run_node` turns into exit code 1;
* accepts an empty list as the start-up value of any array parameter (``initial_path:
  []`` in a parameter file, which rcl cannot type);
* coerces harmless type differences of later changes (a pre-set callback): an integer for a
  double (``goal_radius: 1``) becomes a double, integers for a double array doubles, an
  empty array of any type (``[]``) the declared array type;
* refuses a bad change in the on-set callback with
  ``SetParametersResult(successful=False, reason=...)`` naming the field (bounded text:
  validators quote values with :func:`og_planner.core.models.errors.format_value`);
* gives the values as plain Python values (:meth:`Parameters.values`,
  :meth:`Parameters.get`: floats for doubles, lists for arrays).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import (InvalidParameterValueException, ParameterException,
                               ParameterUninitializedException)
from rclpy.parameter import Parameter

from og_planner.core.models.errors import ProblemError, shorten
from og_planner.ros.refusals import RefusalLog

__all__ = [
    'ARRAY_TYPES',
    'KINDS',
    'ParameterError',
    'ParameterSpec',
    'Parameters',
    'declare',
    'declare_parameters',
    'plain',
]

_T = Parameter.Type
#: ROS parameter type of each spec ``kind``.
KINDS: Dict[str, Parameter.Type] = {
    'string': _T.STRING, 'double': _T.DOUBLE, 'integer': _T.INTEGER, 'bool': _T.BOOL,
    'double_array': _T.DOUBLE_ARRAY, 'integer_array': _T.INTEGER_ARRAY,
    'string_array': _T.STRING_ARRAY,
}
#: The array parameter types (an empty value of any of them fits any other).
ARRAY_TYPES = (_T.BYTE_ARRAY, _T.BOOL_ARRAY, _T.INTEGER_ARRAY, _T.DOUBLE_ARRAY,
               _T.STRING_ARRAY)
#: Default of the probe declaration of :func:`_empty_override` (any typed value).
_NO_OVERRIDE = 'no override'
#: Accepted value types of a declared type besides its own (converted by the pre-set hook).
_WIDENED = {_T.DOUBLE: (_T.INTEGER,), _T.DOUBLE_ARRAY: (_T.INTEGER_ARRAY,)}


class ParameterError(ProblemError):
    """A start-up parameter value the node refuses (the message names the parameter)."""


@dataclass(frozen=True)
class ParameterSpec:
    """One node parameter.

    Attributes
    ----------
    name : str
    kind : str
        A key of :data:`KINDS` (``"double"``, ``"integer_array"``, ...).
    default : Any
    description : str
        Shown by ``ros2 param describe``.
    constraints : str
        The descriptor's ``additional_constraints``.
    read_only : bool
        Set at start-up only.
    range : (low, high), optional
        Inclusive range of a scalar number, put in the descriptor (``IntegerRange`` for
        integers, ``FloatingPointRange`` for doubles); rclpy refuses a value outside it.
    validate : callable, optional
        ``validate(value) -> reason or None``: why a (plain) value is refused.
    dynamic_typing : bool
        Any type is accepted by rclpy (the validator then checks it).
    """

    name: str
    kind: str
    default: Any
    description: str
    constraints: str = ''
    read_only: bool = False
    range: Optional[Tuple[float, float]] = None
    validate: Optional[Callable[[Any], Optional[str]]] = None
    dynamic_typing: bool = False

    @property
    def type(self) -> Parameter.Type:
        """The declared ROS parameter type."""
        return KINDS[self.kind]

    def descriptor(self) -> ParameterDescriptor:
        """Return the descriptor the parameter is declared with."""
        descriptor = ParameterDescriptor(
            name=self.name, type=self.type.value, description=self.description,
            additional_constraints=self.constraints, read_only=self.read_only,
            dynamic_typing=self.dynamic_typing)
        if self.range is not None:
            low, high = self.range
            if self.type == _T.INTEGER:
                descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high),
                                                         step=1)]
            elif self.type == _T.DOUBLE:
                descriptor.floating_point_range = [
                    FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
        return descriptor

    def typed(self, value: Any) -> Any:
        """``value`` as plain Python, converted to the spec's kind where that is harmless."""
        value = plain(value)
        if self.kind == 'double' and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if self.kind == 'double_array' and isinstance(value, list) \
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return [float(v) for v in value]
        return value


def plain(value: Any) -> Any:
    """Return a parameter value as plain Python (``array.array`` / tuple -> list)."""
    if isinstance(value, (str, bytes, bool, int, float)) or value is None:
        return value
    return list(value)


def coerce(spec: ParameterSpec, param: Parameter) -> Parameter:
    """``param`` converted to ``spec``'s type when the difference is harmless."""
    declared = spec.type
    if param.type_ == declared or param.type_ == _T.NOT_SET:
        return param
    if param.type_ in _WIDENED.get(declared, ()):
        if declared == _T.DOUBLE:
            return Parameter(param.name, declared, float(param.value))
        return Parameter(param.name, declared, [float(v) for v in param.value])
    if declared in ARRAY_TYPES and param.type_ in ARRAY_TYPES and len(param.value) == 0:
        return Parameter(param.name, declared, [])
    return param


def _refuse(logger, parameters: Sequence, reason: str,
            refusals: Optional[RefusalLog] = None) -> SetParametersResult:
    names = ', '.join(p.name for p in parameters)
    reason = shorten(reason)
    logger.warning(f'refused parameter change ({names}): {reason}')
    if refusals is not None:
        refusals.record('parameters', reason)
    return SetParametersResult(successful=False, reason=reason)


def declare(node, spec: ParameterSpec) -> None:
    """Declare one parameter (no callbacks); a refused start-up value raises.

    :func:`declare_parameters` calls it for each spec not declared yet; a node calls it
    directly for a parameter it needs before building its other specs (sim_robot's
    ``scenario``).

    Raises
    ------
    ParameterError
        The start-up value has the wrong type or is outside the descriptor's range.
    """
    descriptor = spec.descriptor()
    try:
        empty = spec.type in ARRAY_TYPES and _empty_override(node, spec)
        if empty or (isinstance(spec.default, list) and not spec.default):
            # rclpy infers BYTE_ARRAY from []: declare the type, then set the empty value
            # unless an override gave one (no set-callbacks are registered yet).
            node.declare_parameter(spec.name, spec.type, descriptor, ignore_override=empty)
            try:
                node.get_parameter(spec.name)
            except ParameterUninitializedException:
                node.set_parameters([Parameter(spec.name, spec.type, [])])
        else:
            node.declare_parameter(spec.name, Parameter(spec.name, spec.type,
                                                        spec.default).value, descriptor)
    except InvalidParameterValueException as err:
        # Outside the descriptor's range: in the node's own words where it has them.
        reason = _start_reason(node, spec)
        raise ParameterError(reason or f'invalid parameter {spec.name}: {err}',
                             field=spec.name) from None
    except ParameterException as err:
        hint = ' (write floats as 0.0, not 0)' if 'double' in spec.kind else ''
        raise ParameterError(f'invalid parameter {spec.name}: {err}; expected a '
                             f'{spec.kind}{hint}', field=spec.name) from None


def _start_value(node, spec: ParameterSpec) -> Parameter:
    """Return the start-up value of the undeclared ``spec`` (``NOT_SET``: none or ``[]``).

    Read through a dynamically typed probe declaration, undeclared at once (no callbacks
    are registered yet); its default, :data:`_NO_OVERRIDE`, means "no override".
    """
    node.declare_parameter(spec.name, _NO_OVERRIDE, ParameterDescriptor(dynamic_typing=True))
    try:
        return node.get_parameter(spec.name)
    finally:
        node.undeclare_parameter(spec.name)


def _start_reason(node, spec: ParameterSpec) -> Optional[str]:
    """Return the validator's reason for the start-up value of ``spec`` (``None``: none)."""
    if spec.validate is None or node.has_parameter(spec.name):
        return None
    value = _start_value(node, spec)
    if value.type_ == _T.NOT_SET or value.value == _NO_OVERRIDE:
        return None
    return spec.validate(spec.typed(value.value))


def _empty_override(node, spec: ParameterSpec) -> bool:
    """Whether the start-up value of the array parameter ``spec`` is an empty list.

    rcl cannot type an empty list (``initial_path: []`` in a parameter file, ``-p
    initial_path:=[]``): its override has no type, and declaring the parameter with its
    static type then fails ("parameter ... is not initialized"). The override is read
    through a dynamically typed probe declaration, undeclared at once (no callbacks are
    registered yet): an untyped value means ``[]``.
    """
    if node.has_parameter(spec.name):
        return False
    return _start_value(node, spec).type_ == _T.NOT_SET


class Parameters:
    """The declared parameters of one node (built by :func:`declare_parameters`).

    Attributes
    ----------
    specs : dict of str to ParameterSpec
    refusals : og_planner.ros.refusals.RefusalLog
        Every refused change is recorded here (kind ``parameters``), for the node's
        ``/diagnostics``.
    """

    def __init__(self, node, specs: Sequence[ParameterSpec],
                 check: Optional[Callable[[Dict[str, Any]], Any]] = None,
                 pre_set: Optional[Callable[[List[Parameter]], List[Parameter]]] = None,
                 refusals: Optional[RefusalLog] = None) -> None:
        self._node = node
        self.refusals = RefusalLog(('parameters',)) if refusals is None else refusals
        self.specs: Dict[str, ParameterSpec] = {s.name: s for s in specs}
        self._check = check
        self._pre_set_hook = pre_set

    def get(self, name: str) -> Any:
        """Return the current value of ``name``, typed (:meth:`ParameterSpec.typed`)."""
        return self.specs[name].typed(self._node.get_parameter(name).value)

    def values(self, changes: Sequence[Parameter] = ()) -> Dict[str, Any]:
        """Every value (typed), with ``changes`` (proposed parameters) applied."""
        values = {name: self.get(name) for name in self.specs}
        values.update({p.name: self.specs[p.name].typed(p.value) for p in changes
                       if p.name in self.specs})
        return values

    def reason(self, values: Mapping[str, Any], names: Sequence[str]) -> Optional[str]:
        """Why ``values`` are refused (the validators of ``names``, then the check)."""
        for name in names:
            spec = self.specs[name]
            if spec.validate is not None:
                reason = spec.validate(values[name])
                if reason is not None:
                    return reason
        if self._check is not None:
            try:
                self._check(dict(values))
            except ProblemError as err:
                return str(err)
        return None

    def check_all(self) -> None:
        """Validate every current value (a managed node's new ``configure``).

        Raises
        ------
        ParameterError
            Naming the refused parameter.
        """
        reason = self.reason(self.values(), list(self.specs))
        if reason is not None:
            raise ParameterError(reason)

    def _pre_set(self, parameters: List[Parameter]) -> List[Parameter]:
        out = [coerce(self.specs[p.name], p) if p.name in self.specs else p
               for p in parameters]
        return out if self._pre_set_hook is None else self._pre_set_hook(out)

    def _on_set(self, parameters: List[Parameter]) -> SetParametersResult:
        mine = [p for p in parameters if p.name in self.specs]
        if not mine:
            return SetParametersResult(successful=True)
        for param in mine:
            spec = self.specs[param.name]
            if param.type_ != spec.type and not spec.dynamic_typing:
                return _refuse(self._node.get_logger(), mine,
                               f'{param.name}: expected type {spec.type.name}, got '
                               f'{param.type_.name}', self.refusals)
        reason = self.reason(self.values(mine), [p.name for p in mine])
        if reason is not None:
            return _refuse(self._node.get_logger(), mine, reason, self.refusals)
        return SetParametersResult(successful=True)


def declare_parameters(node, specs: Sequence[ParameterSpec],
                       check: Optional[Callable[[Dict[str, Any]], Any]] = None,
                       pre_set: Optional[Callable[[List[Parameter]], List[Parameter]]] = None,
                       refusals: Optional[RefusalLog] = None) -> Parameters:
    """Declare ``specs`` on ``node``, validate the start-up values, register the callbacks.

    Parameters
    ----------
    node : rclpy.node.Node
    specs : sequence of ParameterSpec
        All the node's parameters (those already declared with :func:`declare` are
        validated and watched too).
    check : callable, optional
        ``check(values)`` on every (typed) value, with a proposed change applied; raises
        :class:`~og_planner.core.models.errors.ProblemError` naming the parameter when the values
        together are invalid (e.g. the planner's problem).
    pre_set : callable, optional
        The node's own pre-set step, on the coerced parameters (rclpy concatenates the
        results of several pre-set callbacks, so a node registers none of its own).
    refusals : og_planner.ros.refusals.RefusalLog, optional
        Where refused changes are recorded (default: a log of its own,
        :attr:`Parameters.refusals`). Values outside a descriptor's range are refused by
        rclpy before the callbacks run and are not recorded.

    Returns
    -------
    params : Parameters
        The declared parameters (typed values, refusal log).

    Raises
    ------
    ParameterError
        A start-up value of the wrong type or refused by a validator or ``check``.
    """
    params = Parameters(node, specs, check, pre_set, refusals)
    for spec in specs:
        if not node.has_parameter(spec.name):
            declare(node, spec)
    params.check_all()
    node.add_pre_set_parameters_callback(params._pre_set)
    node.add_on_set_parameters_callback(params._on_set)
    return params
