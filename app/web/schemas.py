"""Request and answer models of the HTTP contract (docs/api.md), with units, ranges and examples.

Field names carry their unit where it is not SI-obvious (``speed_rpm``,
``fs_hz``, ``power_kw``, ``degree_percent``). These models are the OpenAPI
document's schemas, so their descriptions are what an integrator reads.
"""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, RootModel, ValidationInfo, create_model, field_validator
from pydantic_core import PydanticCustomError

from app.core.times import ServiceTime, in_the_future

ASSET_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$"

GEARBOX_DESCRIPTION = (
    'The gearbox: `{"preset": "<name>"}` (see `GET /v1/gearboxes/presets`), a preset with overrides '
    '(`{"preset": "paper-2mw", "gears": {"planets": 4}}`), or a full parameter object with the fields of '
    "docs/model.md §9 (`gears`, `sun`, `ring`, `carrier`, `planet_mass`, `bearing`, `chain`, `path`, ...). "
    "Unknown fields are an error naming the field. Default: the preset `paper-2mw`."
)


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ProblemDetail(BaseModel):
    """RFC 9457 problem document (``application/problem+json``)."""

    type: str = Field(..., examples=["/problems/invalid-request"])
    title: str = Field(..., examples=["Invalid request"])
    status: int = Field(..., examples=[422])
    detail: str = Field(..., examples=["metadata.fs_hz: must be > 0 [Hz]"])
    instance: str | None = None
    request_id: str | None = None
    errors: list[dict[str, Any]] | None = Field(
        None,
        description="validation failures: `{loc, msg}`",
        examples=[[{"loc": ["body", "metadata", "fs_hz"], "msg": "must be > 0 [Hz]"}]],
    )


# ------------------------------------------------------------------ operations
class Health(BaseModel):
    status: Literal["ok"] = "ok"


class ProblemType(BaseModel):
    """What a problem type (the ``type`` of a problem document) means."""

    type: str = Field(..., examples=["/problems/invalid-request"])
    description: str


class Readiness(BaseModel):
    status: Literal["ready", "unavailable"]
    checks: dict[str, str] = Field(
        ...,
        description="`ok`, or why the part is not usable: database, template_cache, record_store, disk (free "
        "space against PLANETSCOPE_MIN_FREE_MB), workers, keys",
        examples=[{"database": "ok", "template_cache": "ok", "workers": "ok"}],
    )


# ------------------------------------------------------------------ diagnoses
class DiagnosisMetadata(Strict):
    """The `metadata` form field of `POST /v1/diagnoses` (a JSON object)."""

    asset_id: str = Field(
        ..., pattern=ASSET_PATTERN, description="the turbine (letters, digits, `.`, `_`, `-`)", examples=["WTG-01"]
    )
    measured_at: ServiceTime = Field(
        ...,
        description="start of the record, ISO 8601 with a zone (years 1900-8999 in UTC)",
        examples=["2026-12-01T10:00:00Z"],
    )
    fs_hz: float | None = Field(
        None, gt=0, description="sampling rate [Hz]; required unless the file carries it", examples=[5120.0]
    )
    units: Literal["m/s2", "g"] = Field("m/s2", description="units of the samples")
    speed_rpm: float | None = Field(
        None,
        ge=0.5,
        le=200,
        description="carrier (rotor) speed [rpm]; estimated from the record when absent. A given speed is a "
        "measurement (a SCADA mean): it is refined from the record's own lines within `speed_uncertainty_percent`",
        examples=[12.0],
    )
    speed_uncertainty_percent: float | None = Field(
        None,
        ge=0,
        le=20,
        description="standard uncertainty of `speed_rpm` [% of it] (default 1: a SCADA ten-minute mean against the "
        "record's own span); 0 takes the speed as exact",
        examples=[1.0],
    )
    power_kw: float | None = Field(
        None,
        gt=0,
        le=50_000,
        description="transmitted power [kW]; when absent the "
        "verdict is averaged over 25–100 % of rated power (never assumed rated). A given power is a measurement "
        "(a SCADA mean) of uncertainty `power_uncertainty_kw`",
        examples=[2000.0],
    )
    power_uncertainty_kw: float | None = Field(
        None,
        ge=0,
        le=50_000,
        description="standard uncertainty of `power_kw` [kW] (default 5 % of the gearbox's rated power: a SCADA "
        "ten-minute mean against the record's own span; give the ten-minute standard deviation where SCADA keeps "
        "it); the torque-dependent causes are weighed over it (docs/model.md Eq. 118); 0 takes the power as exact",
        examples=[100.0],
    )
    gearbox: dict[str, Any] = Field(
        default_factory=lambda: {"preset": "paper-2mw"},
        description=GEARBOX_DESCRIPTION,
        examples=[{"preset": "paper-2mw"}],
    )
    sensor_angle_deg: float = Field(90.0, ge=-360, le=360, description="angle of the ring-gear sensor [deg]")
    format: Literal["csv", "npy", "wav", "f32le", "json", "uff", "tdms", "hdf5", "mat", "mdf"] | None = Field(
        None, description="the record's format, when the form field and the file name do not tell"
    )
    channel: str | None = Field(None, max_length=255, description="csv column, or TDMS `group/channel`")
    envelope_band_rule: Literal["auto", "kurtogram"] = Field(
        "auto", description="how the envelope band is chosen (auto: fixed mesh orders, as the templates)"
    )
    watch_percent: float = Field(20.0, ge=0, lt=100, description="degree from which the state is watch [%]")
    alarm_percent: float = Field(50.0, ge=0, lt=100, description="degree from which the state is alarm [%]")

    @field_validator("measured_at")
    @classmethod
    def _not_in_the_future(cls, value: dt.datetime, info: ValidationInfo) -> dt.datetime:
        """No later than now plus the clock skew the service allows (``context={"clock_skew_s": s}``; a model
        validated without that context, e.g. a stored one read back, is not held to the clock)."""
        skew = (info.context or {}).get("clock_skew_s")
        why = None if skew is None else in_the_future(value, skew)
        if why is not None:
            raise PydanticCustomError("value_error", "{why}", {"why": why})
        return value

    @field_validator("power_uncertainty_kw")
    @classmethod
    def _with_a_power(cls, value: float | None, info: ValidationInfo) -> float | None:
        # (a power_kw that failed its own check is not in info.data: its error is the one to read)
        if value is not None and "power_kw" in info.data and info.data["power_kw"] is None:
            raise PydanticCustomError(
                "value_error", "is the uncertainty of power_kw: give power_kw with it, or leave this out", {}
            )
        return value

    @field_validator("alarm_percent")
    @classmethod
    def _alarm_above_watch(cls, value: float, info: ValidationInfo) -> float:
        watch = info.data.get("watch_percent")
        if watch is not None and not watch < value:
            raise PydanticCustomError(
                "value_error",
                "must exceed watch_percent ({watch} %), got {alarm} %",
                {"watch": f"{watch:g}", "alarm": f"{value:g}"},
            )
        return value


#: the metadata fields that identify a record (with its content): a correction keeps them
IDENTITY_FIELDS = ("asset_id", "measured_at")


def _correctable(model: type[BaseModel]) -> type[BaseModel]:
    """The upload's metadata fields that describe the record, each optional with no default (left out: kept as
    it was; null: the upload's default), with the upload's own types and ranges: one schema for both."""
    fields: dict[str, Any] = {}
    for name, info in model.model_fields.items():
        if name in IDENTITY_FIELDS:
            continue
        inner: Any = Annotated[(info.annotation, *info.metadata)] if info.metadata else info.annotation
        fields[name] = (inner | None, Field(None, description=info.description, examples=info.examples))
    corrected = create_model("CorrectedMetadata", __base__=Strict, **fields)
    corrected.__doc__ = (
        "The corrected metadata of a stored record: any field of the upload's `metadata` but `asset_id` and "
        "`measured_at` (which identify the record). A field given replaces the diagnosis's value (a `gearbox` "
        "whole); `null` restores the upload's default; a field left out keeps its value."
    )
    return corrected


CorrectedMetadata = _correctable(DiagnosisMetadata)


class DiagnosisCorrection(Strict):
    """`POST /v1/diagnoses/{diagnosis_id}/corrections`: a new diagnosis of the stored record with this metadata."""

    metadata: CorrectedMetadata = Field(  # type: ignore[valid-type]
        ...,
        description="the fields to correct, as in the upload's `metadata`",
        examples=[{"units": "g"}, {"fs_hz": 2560.0, "speed_rpm": 9.5}],
    )


class RecordInfo(BaseModel):
    samples: int
    fs_hz: float
    duration_s: float
    sha256: str
    format: str
    channel: str | None = None


class Line(BaseModel):
    order: int = Field(
        ..., description="harmonic order k (carrier: k f_c; planet pass: m N f_c; sidebands: f_m + k f_c)"
    )
    hz: float = Field(..., description="where the line was read [Hz]")
    amplitude: float | None = Field(None, description="line amplitude [m/s²]")


class OperatingPointOut(BaseModel):
    speed_rpm: float
    speed_source: Literal["metadata", "refined", "estimated", "tacho", "speed_profile"] = Field(
        ...,
        description="where the speed came from: the metadata as told, the metadata refined from the record's own "
        "lines within its uncertainty, estimated from the record's lines (no speed given), a tacho column, or a "
        "speed_rpm column (order-tracked)",
    )
    speed_uncertainty_rpm: float | None = Field(None, description="standard uncertainty of the speed used [rpm]")
    speed_told_rpm: float | None = Field(None, description="the speed the metadata gave [rpm]")
    speed_told_uncertainty_rpm: float | None = Field(None, description="its prior standard uncertainty [rpm]")
    speed_from_lines_rpm: float | None = Field(None, description="what the record's lines alone say [rpm]")
    speed_contradicted: bool | None = Field(
        None, description="the lines put the speed beyond 3 standard deviations of the told one (a wrong speed or fs)"
    )
    speed_variation: float | None = Field(
        None, description="(max − min) / mean of the speeds of the record's three thirds [-]"
    )
    speed_varying: bool | None = Field(
        None, description="the speed varied enough to smear the high-order reads: the path bands were left out"
    )
    power_kw: float | None = None
    power_uncertainty_kw: float | None = Field(
        None,
        description="standard uncertainty of the told power [kW] (null: no power told); the verdict weighs at most "
        "an uncertainty as large as the power itself",
    )
    carrier_hz: float
    mesh_hz: float
    planet_pass_hz: float
    template_speed_rpm: float | None = None
    template_power_kw: float | None = None
    power_source: Literal["metadata", "marginalised"] | None = Field(
        None,
        description="the power came with the record, or was not given and the verdict is averaged over "
        "the plausible powers (power_kw is then the one the record favours)",
    )


class Features(BaseModel):
    model_config = ConfigDict(extra="allow")
    rms: float | None = Field(None, description="RMS acceleration [m/s²]")
    peak: float | None = Field(None, description="peak |acceleration| [m/s²]")
    crest_factor: float | None = None
    kurtosis: float | None = None
    envelope_band_hz: list[float] | None = Field(None, description="[lo, hi] of the envelope band [Hz]")
    carrier_harmonics: list[Line] = Field(default_factory=list, description="envelope lines at k f_c, k = 1..10")
    planet_pass_harmonics: list[Line] = Field(default_factory=list, description="envelope lines at m N f_c")
    fault_to_path_ratio: float | None = Field(None, description="docs/model.md V6 ratio (fault lines / path lines)")
    mesh_sidebands: list[Line] = Field(default_factory=list, description="spectrum lines at f_m + k f_c")
    envelope_band_rule: str | None = Field(
        None, description="how the envelope band was chosen: `auto`, `kurtogram`, or `given` (the band asked for)"
    )
    carrier_phasors: list[list[float]] | None = Field(
        None,
        description="the envelope lines k f_c (k = 1..10) as complex values [re, im] at their bins, phases from "
        "the record's first sample (what a baseline subtracts)",
    )
    fault_noise: list[float] | None = Field(
        None, description="the envelope's noise floor at each fault line k f_c (k not a multiple of N) [m/s²]"
    )
    path_bands: dict[str, Any] | None = Field(
        None, description="the transfer-path band ratios (empty when the speed varied within the record)"
    )
    order_tracked: bool | None = Field(None, description="whether the record was resampled to the carrier angle")
    analysed_duration_s: float | None = Field(None, description="the whole carrier turns kept for the analysis [s]")


CauseName = Literal["healthy", "looseness", "load_sharing", "torque_ripple", "unexplained"]
#: an asset's state in the fleet's filter and counts (`no_verdict`: done without a state, served as null)
FleetState = Literal["alarm", "watch", "normal", "no_verdict", "pending", "failed"]
FleetSort = Literal[
    "state",
    "-state",
    "degree",
    "-degree",
    "asset_id",
    "-asset_id",
    "latest_measured_at",
    "-latest_measured_at",
    "diagnoses",
    "-diagnoses",
    "cause",
    "-cause",
    "condition",
    "-condition",
]


class Cause(BaseModel):
    """One competing explanation of the record's carrier-harmonic lines."""

    model_config = ConfigDict(extra="allow")
    cause: CauseName
    probability: float = Field(..., ge=0, le=1, description="posterior probability of this cause")
    parameter: dict[str, Any] = Field(
        default_factory=dict,
        description=(
            "the cause's own estimate: looseness `{loose_planets, loose_planets_probability, degree_percent, "
            "interval_percent, eccentric_distance_mm, beyond_loss_of_contact}`; load_sharing `{k_gamma, "
            "k_gamma_interval, load_asymmetry, load_asymmetry_interval}` at the record's torque, `torque_ratio` "
            "(that torque over rated) and the same four at rated torque (`k_gamma_at_rated_torque`, …); "
            "torque_ripple `{ripple_1p_percent, interval_percent}`; unexplained `{best_fit}`"
        ),
        examples=[{"k_gamma": 1.12, "k_gamma_interval": [1.06, 1.2]}],
    )


class QualityReason(BaseModel):
    model_config = ConfigDict(extra="allow")
    code: Literal[
        "clipping",
        "dropouts",
        "dropouts_mended",
        "spikes",
        "spikes_mended",
        "dc_offset",
        "drift",
        "speed_contradicted",
        "speed_unconfirmed",
        "speed_varying",
        "noisy",
        "poor_fit",
    ] = Field(..., description="what was found (docs/api.md § Quality lists each with its threshold)")
    level: Literal["good", "uncertain", "bad"]
    message: str = Field(..., description="what was found, with its measured values")
    fix: str = Field(..., description="what to do about it")


class Quality(BaseModel):
    """Whether the record and the model's fit of it can carry a verdict (ISO 13373-1 data validation; OPC UA's
    Good / Uncertain / Bad)."""

    level: Literal["good", "uncertain", "bad"] = Field(
        ..., description="the worst of the reasons; `bad`: no verdict (`severity.state` null)"
    )
    reasons: list[QualityReason] = Field(default_factory=list, description="worst first")


class LoosenessHeadline(BaseModel):
    """The looseness cause's probability and its own degree, side by side."""

    model_config = ConfigDict(extra="allow")
    probability: float = Field(..., ge=0, le=1, description="P(looseness) over every cause, as in `causes`")
    probability_modelled: float | None = Field(
        None, description="P(looseness) over the modelled causes (`unexplained` left out), the one the state follows"
    )
    degree_percent: float | None = Field(None, description="the degree were the planet loose: posterior median [%]")
    interval_percent: list[float] | None = Field(None, description="its 90 % highest-density interval [%]")
    eccentric_distance_mm: float | None = Field(None, description="the outer ring's eccentric distance [mm]")
    loose_planets: str | None = Field(None, description="'1', '2' or 'all': the most probable count")


class BaselineChange(BaseModel):
    degree_percent: float = Field(
        ..., description="change of the looseness evidence since the baseline, as a degree [%]"
    )
    interval_percent: list[float] = Field(..., description="its 90 % interval [%]")


class BaselineComparison(BaseModel):
    model_config = ConfigDict(extra="allow")
    baseline_id: str
    covered: bool = Field(
        True,
        description="whether the baseline has records of this record's operating class; "
        "when not, `change` is null and `reason` says which classes it covers",
    )
    change: BaselineChange | None = Field(
        None, description="the change since the baseline as a looseness degree (null when the class is not covered)"
    )
    significant: bool = Field(..., description="whether the change exceeds what the baseline's own scatter allows")
    reason: str | None = Field(
        None,
        description="when `covered` is false, why: the classes the baseline covers, or that it was built for "
        "another gearbox than the record's (a baseline applies only to records of its own gearbox)",
    )
    turn_probabilities: list[float] | None = Field(
        None,
        description="without a keyphasor the record's carrier angle is known to 1/N rev: the probability of each of "
        "the N turns of its lines onto the baseline's (entry j: turned by j/N rev from where its N f_c line is real "
        "and positive), by how well the causes of change explain each; the change is weighed over them",
    )


class SeverityOut(BaseModel):
    model_config = ConfigDict(extra="allow")
    degree_percent: float | None = Field(
        None,
        description="looseness degree over every modelled cause, posterior median [%]: the degree the state "
        "follows (0 when a cause other than looseness is more probable; `looseness` gives the cause's own degree)",
    )
    interval_percent: list[float] | None = Field(
        None, description="its 90 % highest-density interval [%] over every modelled cause"
    )
    looseness: LoosenessHeadline | None = Field(
        None, description="the looseness cause's probability and its own degree, side by side (the headline)"
    )
    quality: Quality | None = Field(None, description="the record's quality (also at the diagnosis's top level)")
    eccentric_distance_mm: float | None = Field(None, description="outer-ring eccentric distance [mm]")
    state: Literal["normal", "watch", "alarm"] | None = Field(
        None, description="the looseness verdict; null when the record's quality is bad (no verdict)"
    )
    confidence: float | None = Field(None, description="posterior probability of the state")
    exceedance: dict[str, float] | None = Field(
        None,
        description="posterior probability that the degree is at or above each threshold ('watch', 'alarm'); "
        "watch is raised from 0.3 though the median is below it",
    )
    method: str | None = None
    template_set_id: str | None = None
    causes: list[Cause] = Field(default_factory=list, description="the competing causes, most probable first")
    beyond_loss_of_contact: bool | None = Field(
        None, description="the degree lies beyond the loss of bore contact, where the templates stop changing"
    )
    baseline: BaselineComparison | None = Field(
        None, description="the change since the asset's own healthy baseline, when it has one"
    )
    single_record_state: Literal["normal", "watch", "alarm"] | None = Field(
        None, description="with a baseline: the state this record alone would have (null without one)"
    )
    power: dict[str, Any] | None = Field(
        None,
        description="whether the power was given, the power grid [kW] the verdict was averaged over, its "
        "posterior and the estimate",
    )
    goodness_of_fit: dict[str, Any] | None = Field(
        None, description="how well the best template fits the record's reads (χ², degrees of freedom, p)"
    )
    sensor_gain: float | None = Field(None, description="the path gain the planet-pass lines gave [-]")
    planet: dict[str, Any] | None = Field(
        None, description="which planet is loose, when a keyphasor or tacho tells; otherwise why not"
    )


class Iso10816Evaluation(BaseModel):
    """One band of the ISO 10816-21 gearbox evaluation (every field optional: a stored diagnosis is served as it
    was made)."""

    model_config = ConfigDict(extra="allow")
    quantity: str | None = Field(None, description="`acceleration` or `velocity`")
    band: list[float] | None = Field(None, description="[lo, hi] [Hz]")
    value: float | None = Field(None, description="the band's RMS, in `unit`")
    unit: str | None = None
    zone: str | None = Field(None, description="`A/B`, `C` or `D`")
    boundaries: dict[str, float] | None = Field(None, description="the zone boundaries `B/C` and `C/D`, in `unit`")


class Iso10816(BaseModel):
    model_config = ConfigDict(extra="allow")
    zone: str | None = None
    band: str | None = None
    value: float | None = None
    unit: str | None = Field(None, description="the unit of `value` (`m/s2` or `mm/s`)")
    evaluations: list[Iso10816Evaluation] | None = Field(
        None, description="every band the record's rate and length allow; `zone` is the worst"
    )
    provenance: str | None = Field(None, description="the standard and table the zone boundaries come from")


class HistoryEntry(BaseModel):
    """An earlier outcome of a diagnosis, replaced by a re-analysis under a newer model."""

    replaced_at: dt.datetime
    template_set_id: str | None = None
    model_version: str | None = Field(None, description="the model version of the templates it was matched with")
    state: str | None = None
    degree_percent: float | None = Field(None, description="[%]")


class Diagnosis(BaseModel):
    id: str = Field(..., examples=["dg_5f0c2a9e4b7d4c1a8e3f6b2d"])
    asset_id: str
    measured_at: dt.datetime
    received_at: dt.datetime
    status: Literal["pending", "done", "failed"]
    record: RecordInfo
    operating_point: OperatingPointOut | None = None
    features: Features | None = None
    severity: SeverityOut | None = None
    quality: Quality | None = Field(
        None, description="whether the record and the model's fit of it can carry a verdict, and why not"
    )
    evidence: list[str] = Field(default_factory=list, description="short human-readable sentences")
    iso_10816_21: Iso10816 | None = Field(None, description="ISO 10816-21 zone where the record's band allows it")
    job_id: str | None = None
    error: dict[str, Any] | None = Field(None, description="why a failed diagnosis failed")
    history: list[HistoryEntry] = Field(
        default_factory=list, description="earlier outcomes of this record, replaced by re-analyses; oldest first"
    )
    supersedes: str | None = Field(
        None, description="the diagnosis of the same record whose metadata this one corrects (null: a first post)"
    )
    superseded_by: str | None = Field(
        None,
        description="the correction that superseded this diagnosis: it is no longer the asset's reading, and "
        "stays readable (null: current)",
    )
    corrected_fields: list[str] = Field(
        default_factory=list, description="the metadata fields this diagnosis changed from the one it supersedes"
    )


class Accepted(BaseModel):
    """202: the work goes on in a job; poll `status_url`."""

    job_id: str
    status_url: str
    diagnosis_id: str | None = None
    simulation_id: str | None = None
    template_set_id: str | None = None


class DiagnosisList(BaseModel):
    items: list[Diagnosis]
    next_cursor: str | None = Field(None, description="pass as `cursor` for the next page; null on the last")


class SpectrumLine(BaseModel):
    kind: Literal["carrier_harmonic", "planet_pass", "mesh", "mesh_sideband"]
    order: int
    hz: float
    label: str
    amplitude: float | None = None


class Spectrum(BaseModel):
    frequency_hz: list[float] = Field(..., description="[Hz]")
    amplitude: list[float] = Field(..., description="amplitude [m/s²] (envelope: of the band-passed envelope)")
    lines: list[SpectrumLine] = Field(..., description="the kinematic lines, where the analysis read them")


class TrendPoint(BaseModel):
    diagnosis_id: str
    measured_at: dt.datetime
    status: str
    state: str | None = None
    degree_percent: float | None = None
    interval_percent: list[float] | None = None
    speed_rpm: float | None = None
    rms: float | None = None
    kurtosis: float | None = None
    fault_to_path_ratio: float | None = None
    cause: str | None = Field(None, description="the most probable cause")
    baseline_change_percent: float | None = Field(None, description="the change since the baseline [%]")
    baseline_change_interval_percent: list[float] | None = None
    baseline_significant: bool | None = None
    baseline_id: str | None = Field(
        None,
        description="the baseline this point's degree is the change since (the one it was judged against, kept "
        "after that baseline is replaced or removed); null when the record was judged alone",
    )


class TrendBaseline(BaseModel):
    id: str
    created_at: dt.datetime
    classes: list[str]


class ConditionPoint(BaseModel):
    at: dt.datetime
    degree_percent: float = Field(..., description="the fused degree after the record at `at` [%]")
    interval_percent: list[float] = Field(..., description="its 90 % interval [%]")


class TrendCondition(BaseModel):
    """The asset's fused condition as the trend draws it."""

    state: str
    path: list[ConditionPoint] = Field(default_factory=list, description="the fused degree's band over time")
    onset_at: dt.datetime | None = None
    projected_alarm_at: dt.datetime | None = None
    projected_alarm_interval: list[dt.datetime] | None = None


class TrendEvent(BaseModel):
    type: str
    at: dt.datetime


class Trend(BaseModel):
    asset_id: str
    points: list[TrendPoint]
    baseline: TrendBaseline | None = Field(None, description="the asset's baseline, when it has one")
    condition: TrendCondition | None = Field(
        None, description="the condition fused over the records: its band over time, onset and projected alarm"
    )
    events: list[TrendEvent] = Field(default_factory=list, description="the asset's events, oldest first")


class AssetSummary(BaseModel):
    asset_id: str
    diagnoses: int
    latest_measured_at: dt.datetime | None = None
    latest_diagnosis_id: str | None = None
    state: str | None = Field(
        None,
        description="the latest diagnosis's state when it is done (`normal`, `watch`, `alarm`; null: no verdict, "
        "its record's quality is bad), else its status (`pending`, `failed`)",
    )
    degree_percent: float | None = Field(
        None, description="the degree its state follows [%] (the change since the baseline, when one judged it)"
    )
    interval_percent: list[float] | None = Field(None, description="that degree's 90 % interval [%]")
    cause: CauseName | None = Field(None, description="the latest diagnosis's most probable cause")
    cause_probability: float | None = Field(None, description="its probability")
    baseline_id: str | None = Field(None, description="the asset's baseline, when it has one")
    condition: ConditionSummary | None = Field(
        None, description="the condition fused over the asset's records (null: not computed yet)"
    )


ConditionState = Literal["learning", "normal", "watch", "alarm"]


class ConditionSummary(BaseModel):
    """The asset's condition as the fleet lists it (the whole is ``GET /v1/assets/{asset_id}/condition``)."""

    state: ConditionState = Field(
        ...,
        description="the state of the condition fused over the asset's records (docs/api.md § Condition): "
        "`learning` until a record judged against a baseline counts",
    )
    degree_percent: float | None = Field(None, description="the fused degree of the loosest planet now [%]")
    interval_percent: list[float] | None = Field(None, description="its 90 % interval [%]")
    looseness_probability: float | None = Field(None, description="P(degree > 0)")
    since: dt.datetime | None = Field(None, description="when the state left normal (null while normal)")
    records: int = Field(0, description="the records the condition rests on")


class ConditionTransition(BaseModel):
    at: dt.datetime
    from_state: str = Field(..., alias="from")
    to: str
    diagnosis_id: str
    reason: Literal["degree", "unexplained"] | None = Field(
        None,
        description="`degree`: the degree's probabilities made it; `unexplained`: watch for a sustained change no "
        "modelled cause describes (null: computed before the reason was recorded)",
    )

    model_config = ConfigDict(populate_by_name=True, serialize_by_alias=True)


class AssetCondition(ConditionSummary):
    """`GET /v1/assets/{asset_id}/condition`: the condition fused over the asset's records (docs/model.md § 8.5)."""

    asset_id: str
    exceedance: dict[str, float] = Field(
        default_factory=dict, description="P(degree ≥ the watch threshold), P(degree ≥ the alarm threshold)"
    )
    unexplained_change_probability: float | None = Field(
        None, description="P(a sustained change that no modelled cause describes): it raises watch, never alarm"
    )
    onset_at: dt.datetime | None = Field(None, description="the looseness paths' median onset, when P ≥ 0.5")
    growth_percent_per_30d: float | None = Field(None, description="the degree's growth, when P ≥ 0.5 [% per 30 d]")
    growth_interval_percent_per_30d: list[float] | None = Field(None, description="its 90 % interval")
    projected_alarm_at: dt.datetime | None = Field(
        None, description="when the degree reaches the alarm threshold at its growth (null: already, or not loose)"
    )
    projected_alarm_interval: list[dt.datetime] | None = Field(None, description="its 90 % interval")
    first_at: dt.datetime | None = Field(None, description="the first record it rests on")
    last_at: dt.datetime | None = Field(None, description="the newest")
    episode_start: dt.datetime | None = Field(
        None, description="the last maintenance or bearing replacement: records before it do not count"
    )
    baseline_id: str | None = Field(None, description="the baseline its records were judged against")
    quality: dict[str, Any] = Field(
        default_factory=dict,
        description="`level` (good, uncertain, stale; none while learning), `reasons`, the records of the last "
        "week and how many were of good quality; while learning, what the baseline still needs",
    )
    history: list[ConditionTransition] = Field(
        default_factory=list, description="every change of state in the episode, oldest first"
    )
    path: list[ConditionPoint] = Field(
        default_factory=list, description="the fused degree and its 90 % interval over the episode (≤ 200 points)"
    )
    rule: str = Field(..., description="the state rule, in one sentence")
    reanalysis_pending: int = Field(
        0,
        description="the asset's re-analyses queued or running now (0: none): while there are any, the condition "
        "rests on a history partly re-analysed, as it was computed when one of them last ended or a new record came; "
        "the last to end fuses the whole history again",
    )


class BaselineRequest(Strict):
    """`PUT /v1/assets/{asset_id}/baseline`: the healthy records to rest on, by id or by period."""

    diagnosis_ids: list[str] | None = Field(
        None, min_length=1, max_length=500, description="the asset's done diagnoses to rest on"
    )
    since: ServiceTime | None = Field(None, description="or every diagnosis measured at or after this time")
    until: ServiceTime | None = Field(None, description="… and before this one")


class BaselineClass(BaseModel):
    operating_class: str = Field(
        ..., description="`s<i>p<j>`: speed bin i (5 % steps about rated), power bin j (20 % of rated)"
    )
    records: int
    diagnosis_ids: list[str]
    speed_rpm: list[float] = Field(..., description="[lowest, highest] carrier speed of its records [rpm]")
    power_kw: list[float] = Field(..., description="[lowest, highest] power of its records [kW]")
    fault_lines: list[float] = Field(..., description="the mean fault lines k f_c (k ∤ N) over the planet-pass line")
    scatter: list[float] = Field(..., description="their record-to-record scatter [-]")
    bands: dict[str, float] = Field(..., description="the mean transfer-path band ratios (log)")


class BaselineRecord(BaseModel):
    diagnosis_id: str
    measured_at: dt.datetime | None = None


class Baseline(BaseModel):
    id: str
    asset_id: str
    created_at: dt.datetime
    created_by: str
    selection: dict[str, Any]
    classes: list[BaselineClass]
    min_records_per_class: int = Field(..., description="fewest healthy records an operating class needs")
    records: list[BaselineRecord]


#: What was done to an asset that changes what its records mean (a learned baseline starts again after it).
AssetEventType = Literal["maintenance", "bearing_replaced", "sensor_replaced"]


class AssetEventRequest(Strict):
    """`POST /v1/assets/{asset_id}/events`: something done to the asset, and when."""

    type: AssetEventType = Field(..., description="what was done", examples=["bearing_replaced"])
    at: ServiceTime = Field(
        ..., description="when it was done, ISO 8601 with a zone (not in the future)", examples=["2026-11-03T08:00:00Z"]
    )
    note: str | None = Field(None, max_length=500, description="free text for the people who read the history")


class AssetEvent(BaseModel):
    id: str = Field(..., examples=["ev_5f0c2a9e4b7d4c1a8e3f6b2d"])
    asset_id: str
    type: AssetEventType
    at: dt.datetime
    note: str | None = None
    created_at: dt.datetime
    created_by: str = Field(..., description="the name of the key (or `command line`) that recorded it")


class AssetEventList(BaseModel):
    items: list[AssetEvent]


class FleetCounts(BaseModel):
    """Assets per state, over every page of the fleet the other filters select (the `state` filter aside)."""

    alarm: int
    watch: int
    normal: int
    no_verdict: int = Field(..., description="done, without a state (the record's quality is bad)")
    pending: int
    failed: int


class AssetList(BaseModel):
    items: list[AssetSummary]
    next_cursor: str | None = None
    total: int = Field(..., description="how many assets every page of this query holds together")
    counts: FleetCounts


class RecentPoint(BaseModel):
    diagnosis_id: str
    measured_at: dt.datetime
    status: str
    state: str | None = None
    degree_percent: float | None = None


class RecentTrend(BaseModel):
    asset_id: str
    points: list[RecentPoint] = Field(..., description="its newest diagnoses, oldest first (none: empty)")


class RecentTrends(BaseModel):
    items: list[RecentTrend] = Field(..., description="one per asset asked for, in the order asked")


# ------------------------------------------------------------------ simulations and templates
class Fault(Strict):
    planet: int = Field(1, ge=1, le=32, description="which planet's bearing is loose (1-based)")
    degree_percent: float = Field(0.0, ge=0, lt=100, description="looseness degree [%]; 0 is healthy")


SimulationOutput = Literal["signal", "spectrum", "envelope", "support_stiffness"]


class SimulationRequest(Strict):
    gearbox: dict[str, Any] = Field(default_factory=lambda: {"preset": "paper-2mw"}, description=GEARBOX_DESCRIPTION)
    speed_rpm: float = Field(12.0, ge=0.5, le=200, description="carrier speed [rpm]")
    power_kw: float | None = Field(None, gt=0, le=50_000, description="power [kW]; rated when absent")
    fault: Fault = Field(default_factory=Fault)
    fs_hz: float = Field(5120.0, gt=0, le=100_000, description="sampling rate [Hz]")
    duration_s: float = Field(30.0, gt=0, description="record length [s] (at most PLANETSCOPE_MAX_SIMULATION_S)")
    outputs: list[SimulationOutput] = Field(
        default_factory=lambda: list[SimulationOutput](["spectrum"]),
        max_length=4,
        description="what the answer carries; the signal is always stored",
    )
    fmax_hz: float | None = Field(None, gt=0, description="cut the returned spectra at this frequency [Hz]")


class SimulationAsPosted(RootModel[dict[str, Any]]):
    """The simulation's request as it was posted, with its defaults filled in (the fields of SimulationRequest
    when it was made). A schema of its own: inline, a generated client named it ``SimulationRequest`` (the parent's
    name and the field's) and, the name taken, dropped the whole Simulation model."""


class Simulation(BaseModel):
    id: str
    status: Literal["pending", "done", "failed"]
    created_at: dt.datetime
    request: SimulationAsPosted
    summary: dict[str, Any] | None = None
    spectrum: dict[str, Any] | None = None
    envelope: dict[str, Any] | None = None
    support_stiffness: dict[str, Any] | None = None
    features: dict[str, Any] | None = None
    signal_url: str | None = None
    job_id: str | None = None
    error: dict[str, Any] | None = None


def _default_degrees() -> tuple[float, ...]:
    from model.diagnosis.templates import DEFAULT_DEGREES

    return DEFAULT_DEGREES


class TemplateRequest(Strict):
    gearbox: dict[str, Any] = Field(default_factory=lambda: {"preset": "paper-2mw"}, description=GEARBOX_DESCRIPTION)
    speed_rpm: float = Field(..., ge=0.5, le=200, description="carrier speed [rpm]", examples=[12.0])
    power_kw: float | None = Field(None, gt=0, le=50_000, description="power [kW]; rated when absent")
    fs_hz: float = Field(5120.0, gt=0, le=100_000, description="sampling rate [Hz]")
    duration_s: float | None = Field(
        None, gt=0, description="template record length [s]; default whole carrier turns, at least 3 turns and 15 s"
    )
    degrees_percent: list[float] = Field(
        default_factory=lambda: list(_default_degrees()),
        min_length=2,
        max_length=50,
        description="one-planet looseness degrees [%], with 0 (default 0, 1, 2.5, 5, 10, 15, 20, 30, …, 90)",
    )


class TemplateSet(BaseModel):
    id: str = Field(
        ...,
        description="hash of everything that determines the set (parameters, operating point, "
        "f_s, duration, degrees, model and analysis versions)",
    )
    gearbox: str | None = Field(None, description="preset name, when the parameters are a preset's")
    gearbox_hash: str
    speed_rpm: float
    power_kw: float
    fs_hz: float
    duration_s: float
    degrees_percent: list[float]
    model_version: str
    analysis_version: str
    build_seconds: float
    created_at: dt.datetime
    features: list[dict[str, Any]] | None = Field(None, description="docs/model.md §8 features at each degree")


class TemplateSetList(BaseModel):
    items: list[TemplateSet]
    next_cursor: str | None = None


class Preset(BaseModel):
    name: str
    description: str
    parameters: dict[str, Any]


class PresetList(BaseModel):
    items: list[Preset]
    next_cursor: str | None = None


class KinematicsRequest(Strict):
    gearbox: dict[str, Any] = Field(default_factory=lambda: {"preset": "paper-2mw"}, description=GEARBOX_DESCRIPTION)
    speed_rpm: float = Field(..., ge=0.5, le=200, description="carrier speed [rpm]", examples=[12.0])


class Kinematics(BaseModel):
    model_config = ConfigDict(extra="allow")
    speed_rpm: float
    frequencies_hz: dict[str, float] = Field(..., description="fault-frequency table [Hz]")
    frames: dict[str, str] = Field(..., description="the frame each frequency is seen in")


# ------------------------------------------------------------------ jobs
class Job(BaseModel):
    id: str
    kind: Literal["diagnosis", "template", "simulation", "reanalysis"]
    status: Literal["queued", "running", "done", "failed", "cancelled"]
    progress: float = Field(..., ge=0, le=1)
    result_url: str | None = None
    error: dict[str, Any] | None = None
    created_at: dt.datetime
    started_at: dt.datetime | None = None
    finished_at: dt.datetime | None = None
    attempts: int = 0
    waiting_for: str | None = Field(None, description="the template job this job waits on")


# ------------------------------------------------------------------ notifications and webhooks
NotificationType = Literal[
    "asset.state_changed", "record.quality_bad", "asset.silent", "diagnosis.failed", "job.failed"
]
SubscriptionState = Literal["normal", "watch", "alarm"]
#: an asset id, or a prefix of ids ending in `*`
ASSET_SELECTOR_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}\*?$"
WEBHOOK_ID_PATTERN = r"^wh_[0-9a-f]{24}$"
DELIVERY_ID_PATTERN = r"^dl_[0-9a-f]{24}$"


class WebhookRequest(Strict):
    """`POST /v1/webhooks`: where to deliver which notifications."""

    url: str = Field(
        ...,
        min_length=8,
        max_length=2048,
        description="the receiver, http:// or https:// (https for anything past the plant network); it must "
        "resolve to public addresses unless the operator allows its network (PLANETSCOPE_WEBHOOK_ALLOWED_NETWORKS)",
        examples=["https://scada.example.com/hooks/planetscope"],
    )
    events: list[NotificationType] = Field(
        ..., min_length=1, max_length=5, description="the notification types it receives"
    )
    asset_ids: list[Annotated[str, Field(pattern=ASSET_SELECTOR_PATTERN)]] | None = Field(
        None,
        max_length=1000,
        description="only these assets' notifications: ids, or prefixes ending in `*` (`WTG-0*`); absent: every "
        "asset's, and those of no asset (a template job's failure)",
        examples=[["WTG-07", "FARM2-*"]],
    )
    min_state: SubscriptionState | None = Field(
        None,
        description="asset.state_changed only when the state left or entered is at least this one (`watch`: "
        "entering and leaving watch or alarm; the clearing of an alarm is delivered too)",
    )
    description: str | None = Field(None, max_length=200, description="for the people who read the list")


class WebhookChange(Strict):
    """`PATCH /v1/webhooks/{webhook_id}`: the fields to change; `rotate_secret` makes a new secret (answered once)."""

    url: str | None = Field(None, min_length=8, max_length=2048)
    events: list[NotificationType] | None = Field(None, min_length=1, max_length=5)
    asset_ids: list[Annotated[str, Field(pattern=ASSET_SELECTOR_PATTERN)]] | None = Field(None, max_length=1000)
    min_state: SubscriptionState | None = None
    enabled: bool | None = None
    description: str | None = Field(None, max_length=200)
    rotate_secret: bool = False


class Webhook(BaseModel):
    id: str = Field(..., examples=["wh_5f0c2a9e4b7d4c1a8e3f6b2d"])
    url: str
    events: list[NotificationType]
    asset_ids: list[str] | None = None
    min_state: SubscriptionState | None = None
    enabled: bool
    description: str | None = None
    created_at: dt.datetime
    created_by: str
    updated_at: dt.datetime
    secret: str | None = Field(
        None,
        description="the signing secret (`whsec_` and base64): given only when the webhook is made or its secret "
        "rotated; verify each delivery with it (Standard Webhooks)",
    )
    deliveries: dict[str, int] | None = Field(None, description="its deliveries by status: pending, delivered, dead")


class WebhookList(BaseModel):
    items: list[Webhook]


class Notification(BaseModel):
    """What was notified; its `id` is the `webhook-id` of every delivery of it."""

    id: str = Field(..., examples=["msg_0d1e2f3a4b5c6d7e8f9a0b1c"])
    type: NotificationType
    asset_id: str | None = None
    timestamp: dt.datetime = Field(..., description="when it was written (the change's commit)")
    data: dict[str, Any]


class NotificationList(BaseModel):
    items: list[Notification]


class Delivery(BaseModel):
    id: str = Field(..., examples=["dl_0d1e2f3a4b5c6d7e8f9a0b1c"])
    webhook_id: str
    status: Literal["pending", "delivered", "dead"]
    attempts: int
    next_attempt_at: dt.datetime | None = Field(None, description="when it is tried next (pending only)")
    last_attempt_at: dt.datetime | None = None
    last_status_code: int | None = None
    last_error: str | None = None
    delivered_at: dt.datetime | None = None
    notification: Notification


class DeliveryList(BaseModel):
    items: list[Delivery]


class ExpectedInterval(Strict):
    """`PATCH /v1/assets/{asset_id}`: how long the asset may go without a record before it is silent."""

    expected_interval_s: float | None = Field(
        ...,
        ge=60,
        le=90 * 86400,
        description="[s]; null: learned from its cadence (3 × its median interval between records, at least an hour)",
    )


class AssetSettings(BaseModel):
    asset_id: str
    expected_interval_s: float | None
    learned_interval_s: float | None = Field(None, description="the interval learned from its cadence [s]")
    silent_since: dt.datetime | None = None
