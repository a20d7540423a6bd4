# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""One typed configuration: the dataclasses define every parameter, the rest is generated."""

from array import array
from dataclasses import dataclass, fields, replace
import math
from pathlib import Path

from hyperarm_control.law import controller_report
from hyperarm_control.law.pd_law import PDLaw
from hyperarm_control.law.presets import Preset
from hyperarm_control.law.stability import certify, error_dynamics, live_gain_conditions
from hyperarm_sim.config import params
from hyperarm_sim.config.loop_settings import LoopSettings
from hyperarm_sim.config.params import (coerce, defaults, FIELDS, params_text, read_params_file,
                                        SCHEMA, SOURCES)
from hyperarm_sim.config.params_doc import COMMAND, render
from hyperarm_sim.config.settings import (CosineShape, DesiredShape, GridSettings, InitialShape,
                                          NodeSettings, PDGains, SimSettings)
from hyperarm_sim.config.typed import param, parameters, Settings, spec_of
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.physics.arm import ArmParams
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / 'docs' / 'PARAMETERS.md'


def table_rows(text: str) -> dict[tuple[str, str], list[str]]:
    """Return (section key, parameter name) -> the cells of its row in PARAMETERS.md."""
    rows, section = {}, ''
    for line in text.splitlines():
        if line.startswith('## '):
            section = line.split('`')[1] if '`' in line else ''
        elif section and line.startswith('| `'):
            cells = [c.strip() for c in line.strip('|').split(' | ')]
            rows[section, cells[0].strip('`')] = cells
    return rows


def owners() -> set[type]:
    """Every dataclass that declares a parameter field, nested ones included."""
    return {p.owner for cls, _ in SOURCES for p in parameters(cls)}


# --- generated artefacts -----------------------------------------------------------------
def test_parameters_md_is_what_the_generator_writes():
    assert DOC.is_file(), f'docs/PARAMETERS.md is missing: generate it with `{COMMAND}`'
    assert DOC.read_text() == render(), \
        f'docs/PARAMETERS.md is stale: regenerate it with `{COMMAND}`'


def test_the_doc_lists_every_parameter_in_each_of_its_sections_with_its_unit():
    rows = table_rows(render())
    declared = {cls.__name__ for cls in owners()}
    for field in SCHEMA:
        for section in field.sections:
            cells = rows[params.section_key(section), field.name]
            _name, _kind, default, unit, _range, live, meaning, source = cells
            assert unit == (field.unit or '—'), field.name
            assert live == ('live' if field.live else 'read-only'), field.name
            assert field.doc.replace('|', '\\|') in meaning, field.name
            assert {s.split('.')[0] for s in source.strip('`').split(', ')} <= declared
    assert len(rows) == sum(len(f.sections) for f in SCHEMA)


def test_every_dimensional_parameter_states_its_unit():
    for field in SCHEMA:
        if field.kind is float:
            assert field.unit, f'{field.name}: its doc gives no [unit]: {field.doc!r}'
        else:
            assert not field.unit, f'{field.name} is a {field.kind.__name__} with a unit'


def test_the_descriptors_come_from_the_dataclass_fields():
    pytest.importorskip('rcl_interfaces.msg')
    from hyperarm_sim.ros.node_support import descriptor
    for field in SCHEMA:
        desc = descriptor(field)
        assert desc.description == field.doc and desc.read_only == (not field.live)
        ranges = [(r.from_value, r.to_value) for r in desc.floating_point_range]
        assert ranges == ([] if field.low is None else [(field.low, field.high)]), field.name


# --- the dataclasses are the source ------------------------------------------------------
def test_every_schema_field_is_a_dataclass_field_with_the_same_default_and_metadata():
    declared = {}
    for cls, sections in SOURCES:
        for p in parameters(cls):
            declared.setdefault(p.name, []).append(p)
            field = FIELDS[p.name]
            owner_field = {f.name: f for f in fields(p.owner)}[p.attribute]
            # nan is an unset field's default, and nan != nan: compare representations
            assert repr(field.default) == repr(owner_field.default) == repr(p.default), p.name
            spec = spec_of(owner_field)
            assert (field.doc, field.live, field.low, field.high, field.rule) == (
                spec.doc, spec.live, spec.low, spec.high, spec.rule), p.name
            assert field.sections == (spec.sections or sections), p.name
            assert isinstance(p.default, field.kind), p.name
    assert set(declared) == set(FIELDS)
    shared = {name for name, found in declared.items() if len(found) > 1}
    assert shared == {'tau_limit'}  # PDGains and LoopSettings, through one function


def test_the_defaults_build_each_dataclass_at_its_own_defaults():
    values = defaults()
    for cls in (ArmParams, GridSettings, SimSettings, PDGains, DesiredShape, NodeSettings):
        assert cls.from_values(values) == cls(), cls.__name__
    assert LoopSettings.from_values(values) == LoopSettings(period_ns=1_000_000,
                                                            backbone_every=50)
    assert SimSettings().initial == InitialShape()


def test_the_defaults_are_the_default_preset_and_certified_stable():
    """A node started without a params file runs the arm of `make demo`, not Section 4."""
    preset = read_params_file(params.resolve_preset(params.DEFAULT_PRESET))
    assert {name: value for name, value in defaults().items() if name in preset} == preset
    bare = Preset.defaults()
    certificate = certify(bare.model, bare.law)
    assert certificate.stable and certificate.spectrum.abscissa < -0.2


def test_the_safe_moment_defaults_to_the_feed_forward_the_presets_hold():
    # LoopSettings once defaulted to 0 while the schema said -3.8; the schema's value stays
    settings = LoopSettings.from_values(defaults())
    assert settings.safe_moment == PDGains().tau_d == -3.8
    for preset in ('paper_section4', 'stable', 'describing_function'):
        loaded = Preset.load(preset)
        assert loaded.values['safe_moment'] == loaded.values['tau_d']


def test_two_different_declarations_of_one_name_are_refused(monkeypatch):
    @dataclass(frozen=True)
    class One(Settings):
        tau_limit: float = param(1.0, 'limit [N m]')

    @dataclass(frozen=True)
    class Other(Settings):
        tau_limit: float = param(2.0, 'limit [N m]')
    monkeypatch.setattr(params, 'SOURCES', ((One, (params.SIM_NODE,)),
                                            (Other, (params.SIM_NODE,))))
    with pytest.raises(TypeError, match='One.tau_limit and Other.tau_limit'):
        params._schema()


def test_the_dataclass_rules_raise_with_the_parameters_name():
    cases = [
        (lambda: ArmParams(length=-1.0), 'arm.length: must be > 0 (got -1.0)'),
        (lambda: ArmParams(rho_g=-0.5), 'arm.rho_g: must be >= 0 (got -0.5)'),
        (lambda: ArmParams(gravity_model='moon'),
         "arm.gravity_model: must be one of none, sine (got 'moon')"),
        (lambda: GridSettings(nodes=3), 'grid.nodes: must be >= 5 (got 3)'),
        (lambda: InitialShape(amplitude=math.nan),
         'initial.amplitude: must be a finite real number (got nan)'),
        (lambda: PDGains(tau_limit=0.0), 'tau_limit: must be > 0 (got 0.0)'),
        (lambda: PDGains(k1=math.inf), 'k1: must be a finite real number (got inf)'),
        (lambda: SimSettings(dt=1e-3, control_period=1.5e-3),
         'control_period: must be a whole multiple of dt = 0.001 (got 0.0015)'),
        (lambda: LoopSettings(period_ns=1, command_timeout=0.0),
         'command_timeout: must be > 0 (got 0.0)'),
        (lambda: LoopSettings(period_ns=1, wait_for_subscribers=1.5),
         'wait_for_subscribers: must be an integer (got 1.5)'),
        (lambda: NodeSettings(tracking_every=0), 'tracking_every: must be >= 1 (got 0)'),
        (lambda: coerce('tracking_every', -3), 'tracking_every: must be >= 1 (got -3)'),
        # an integer array parameter, as rclpy gives one from `param set ... k1 [1,2]`
        (lambda: coerce('k1', array('q', [1, 2])), None),
    ]
    for build, message in cases:
        with pytest.raises(ParameterError) as err:
            build()
        if message is None:  # shown as written, not as array('q', [1, 2])
            assert str(err.value).endswith('(got [1, 2])'), err.value
        else:
            assert str(err.value) == message


def test_the_actuator_limit_is_finite_and_positive_everywhere():
    for bad in (math.inf, -math.inf, math.nan):
        with pytest.raises(ParameterError, match='tau_limit: must be a finite number'):
            coerce('tau_limit', bad)
        with pytest.raises(ParameterError, match='tau_limit: must be a finite'):
            PDGains(tau_limit=bad)
    for bad in (0.0, -1.0):
        with pytest.raises(ParameterError, match='tau_limit: must be > 0'):
            PDGains(tau_limit=bad)
    for name in ('stable', 'paper_section4', 'describing_function'):
        preset = Preset.load(name)
        limit = preset.values['tau_limit']
        kappa_max = limit / preset.arm.bending_stiffness  # EI kappa_max, kappa_max = 4 pi
        assert math.isfinite(limit) and kappa_max == pytest.approx(4 * math.pi, rel=1e-3)
    with pytest.raises(ParameterError, match='k1: must be a finite number'):
        coerce('k1', math.inf)


# --- params files ------------------------------------------------------------------------
def test_a_params_file_of_the_defaults_reads_back_to_the_defaults(tmp_path):
    path = tmp_path / 'defaults.yaml'
    path.write_text(params_text(defaults()))
    assert read_params_file(path) == defaults()
    assert Preset.load(str(path)).values == defaults()


def test_a_params_file_of_a_preset_reads_back_to_the_preset(tmp_path, stable):
    path = tmp_path / 'stable.yaml'
    path.write_text(params_text(stable.values))
    assert read_params_file(path) == dict(stable.values)


# --- one definition each -----------------------------------------------------------------
def test_c_minus_lambda_ei_is_taken_in_one_place(monkeypatch, stable):
    model, law = stable.model, stable.law
    eta = model.gravity.eta
    arm, k1 = model.arm, law.gains.k1
    live = {c.name: c.margin for c in live_gain_conditions(model, law)}
    assert live['theorem1_k1'] == k1 - arm.net_elastic(law.output.lam_continuous) - eta
    assert live['error_stiffness'] == k1 - arm.net_elastic(law.output.lam) - eta
    assert error_dynamics(model, law).stiffness == live['error_stiffness']
    before = {c.name: c.margin for c in certify(model, law).conditions}

    shift = 0.75
    original = ArmParams.net_elastic
    monkeypatch.setattr(ArmParams, 'net_elastic', lambda self, lam: original(self, lam) + shift)
    live_after = {c.name: c.margin for c in live_gain_conditions(model, law)}
    cert_after = certify(model, law)
    after = {c.name: c.margin for c in cert_after.conditions}
    for name in ('theorem1_k1', 'error_stiffness'):
        assert live_after[name] == pytest.approx(live[name] - shift, abs=1e-12)
        assert after[name] == pytest.approx(before[name] - shift, abs=1e-12)
    assert after['remark2_k1'] == pytest.approx(before['remark2_k1'] - shift, abs=1e-12)
    # the equilibrium check of q_d uses it too: c - k^2 EI no longer vanishes for stable
    assert cert_after.equilibrium.interior_l2 > 0.1


def test_the_live_gate_and_the_certificate_state_their_shared_conditions_alike(stable):
    heavy = stable.replace(arm__rho_g=3.0, arm__gravity_model='sine')
    for preset in (stable, stable.replace(k1=2.0, k2=0.1), heavy):
        live = {c.name: c for c in live_gain_conditions(preset.model, preset.law)}
        full = {c.name: c for c in certify(preset.model, preset.law).conditions}
        shared = set(live) & set(full) - {'theorem1_k2'}  # (3.5) live at gamma/beta -> 0
        assert shared == {'k1_positive', 'k2_positive', 'theorem1_k1', 'error_damping',
                          'error_stiffness'}
        for name in shared:
            assert live[name] == full[name]


def test_the_desired_and_the_initial_shape_are_one_cosine(monkeypatch, stable):
    grid = stable.grid
    shape = {'amplitude': 0.7, 'wavenumber': 2.5}
    expected = 0.7 * np.cos(2.5 * grid.s)
    np.testing.assert_array_equal(DesiredShape(**shape).sample(grid), expected)
    np.testing.assert_array_equal(InitialShape(**shape).sample(grid), expected)
    preset = stable.replace(initial__amplitude=0.7, initial__wavenumber=2.5,
                            desired__amplitude=0.7, desired__wavenumber=2.5)
    np.testing.assert_array_equal(preset.initial_state().q, preset.law.q_desired)

    monkeypatch.setattr(CosineShape, 'sample', lambda self, grid: np.full(grid.nodes, 0.25))
    fresh = stable.replace(k1=17.0)  # a new law, built under the patch
    np.testing.assert_array_equal(fresh.law.q_desired, 0.25)
    np.testing.assert_array_equal(fresh.initial_state().q, 0.25)


def test_the_law_reads_exactly_its_parameter_list(stable):
    assert PDLaw.PARAMETERS == ('k1', 'k2', 'tau_d', 'tau_limit', 'desired.amplitude',
                                'desired.wavenumber')
    assert controller_report.LAW_PARAMETERS == tuple(
        n for n in PDLaw.PARAMETERS if FIELDS[n].live)
    absent = object()  # the law would fail on it if it read any other parameter
    only_law = {name: (value if name in PDLaw.PARAMETERS else absent)
                for name, value in stable.values.items()}
    base = PDLaw.from_values(stable.arm, stable.output, only_law)
    for name in PDLaw.PARAMETERS:
        changed = dict(only_law, **{name: 10.0 if name == 'tau_limit' else only_law[name] + 0.5})
        law = PDLaw.from_values(stable.arm, stable.output, changed)
        assert (law.feedback.offset, law.feedback.limit) != (base.feedback.offset,
                                                             base.feedback.limit) \
            or not np.array_equal(law.feedback.gain_q, base.feedback.gain_q) \
            or not np.array_equal(law.feedback.gain_v, base.feedback.gain_v), name


def test_a_changed_schema_field_replaces_the_dataclass_value():
    gains = PDGains.from_values(dict(defaults(), k1=30.0))
    assert gains == replace(PDGains(), k1=30.0)
