"""Hostile and odd XML files (models, controls): entity expansion, external entities,
XInclude, unknown encodings, a 64 MB token, deep nesting, numbers that are not ASCII
decimal, properties holding elements. Each broken fixture is in tests/data/broken."""

from __future__ import annotations

import time

import pytest

from thelen import FileFormatError
from thelen.io import read_controls, read_osim
from thelen.io import _xml

from broken_files import BROKEN, assert_broken

MUSCLE = (
    '<?xml version="1.0" encoding="UTF-8" ?>\n<OpenSimDocument Version="40000"><Model name="m"><ForceSet><objects>'
    '<Thelen2003Muscle name="m">{inside}</Thelen2003Muscle>{after}</objects></ForceSet></Model></OpenSimDocument>\n'
)


def _osim(tmp_path, inside="<max_isometric_force>1200</max_isometric_force>", after=""):
    path = tmp_path / "m.osim"
    path.write_text(MUSCLE.format(inside=inside, after=after), encoding="utf-8")
    return path


# -- XML attacks are refused, by name -----------------------------------------------------------
@pytest.mark.parametrize(
    "name, problem",
    [
        ("entity_expansion.osim", "document type declaration <!DOCTYPE OpenSimDocument"),
        ("external_entity.osim", "document type declaration"),
        ("xinclude.osim", "XInclude element <xi:include>, which is not followed"),
        ("unknown_encoding.osim", "cannot decode the file: unknown encoding: bogus"),
    ],
)
def test_xml_attacks_and_bad_encodings_are_refused(name, problem):
    assert_broken(read_osim, name, problem)


def test_a_doctype_is_refused_in_controls_too(tmp_path):
    path = tmp_path / "c.xml"
    path.write_text('<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY v "0.5">]>\n<OpenSimDocument Version="40000">'
                    '<ControlSet><objects><ControlConstant name="a"><value>&v;</value></ControlConstant></objects>'
                    "</ControlSet></OpenSimDocument>")
    with pytest.raises(FileFormatError, match="document type declaration"):
        read_controls(path)


def test_even_a_harmless_entity_is_refused(tmp_path):
    """The refusal is ours, not only expat's amplification limit: one small entity, which
    expat would expand, is refused just the same."""
    path = _osim(tmp_path, inside="<max_isometric_force>&f;</max_isometric_force>")
    path.write_text(path.read_text().replace("?>\n", '?>\n<!DOCTYPE OpenSimDocument [<!ENTITY f "1200">]>\n', 1))
    with pytest.raises(FileFormatError, match="DOCTYPE"):
        read_osim(path)


@pytest.mark.parametrize(
    "declare, tag",
    [
        ('xmlns:inc="http://www.w3.org/2001/XInclude"', "inc:include"),  # any prefix
        ('xmlns="http://www.w3.org/2001/XInclude"', "include"),  # the default namespace
    ],
)
def test_xinclude_is_refused_under_any_prefix(tmp_path, declare, tag):
    path = _osim(tmp_path, inside=f'<max_isometric_force><{tag} {declare} href="/etc/hostname" parse="text"/>'
                                  "</max_isometric_force>")
    with pytest.raises(FileFormatError, match=f"XInclude element <{tag}>, which is not followed"):
        read_osim(path)


def test_the_xinclude_namespace_is_followed_in_scope_only(tmp_path):
    """A declaration holds for its element and what it encloses; a prefix bound to another namespace
    further in, a name after the declaring element's end, an unprefixed name whose default namespace
    is undeclared again, are ordinary elements."""
    after = ('<G xmlns:xi="http://www.w3.org/2001/XInclude"><H xmlns:xi="urn:other"><xi:include/></H></G>'
             "<xi:include/><p:J xmlns='http://www.w3.org/2001/XInclude' xmlns:p='urn:p'><K xmlns=''/></p:J>")
    assert read_osim(_osim(tmp_path, after=after)).names == ["m"]


# -- names: every name XML 1.0 allows, no namespace processing -------------------------------------
@pytest.mark.parametrize(
    "name",
    ["HuntCrossleyForce::ContactParametersSet", "ElasticFoundationForce::ContactParameters", "a:b:c", ":lead",
     "trail:", "_x.y-z", "Müskel", "名前", "xmlns:thing"],
)
def test_any_xml_name_is_read(tmp_path, name):
    """OpenSim's parser has no namespaces: '::' (its contact parameters), several or leading colons,
    an undeclared prefix are plain XML 1.0 names, and so is any letter of any script."""
    model = read_osim(_osim(tmp_path, after=f'<{name} {name}="1"><stiffness>1e8</stiffness></{name}>'))
    assert model.names == ["m"] and float(model["m"].max_isometric_force) == 1200.0


def test_a_default_namespace_does_not_rename_the_elements(tmp_path):
    """With namespace processing <OpenSimDocument xmlns="..."> became '{...}OpenSimDocument'
    ('not an OpenSim file'); OpenSim reads it as <OpenSimDocument>."""
    path = _osim(tmp_path)
    path.write_text(path.read_text().replace('Version="40000"', 'Version="40000" xmlns="urn:x" xmlns:p="urn:p"'))
    assert read_osim(path).version == 40000


def test_a_name_xml_refuses_is_still_malformed(tmp_path):
    path = _osim(tmp_path, after="<1abc/>")
    with pytest.raises(FileFormatError, match=r"malformed XML \(not well-formed \(invalid token\): line 2"):
        read_osim(path)


# -- linear time ------------------------------------------------------------------------------------
@pytest.mark.parametrize("where", ["comment", "text"])
def test_a_64_mb_token_parses_in_linear_time(tmp_path, where):
    """One 64 MB token: ElementTree.parse with expat 2.5 took 33 s (quadratic); now about 1 s."""
    size = 64 << 20
    path = tmp_path / "huge.osim"
    token = b"<!--" + b"a" * size + b"-->" if where == "comment" else b"<name>" + b"x" * size + b"</name>"
    path.write_bytes(MUSCLE.format(inside="@", after="").encode().replace(b"@", token))
    start = time.perf_counter()
    model = read_osim(path)
    elapsed = time.perf_counter() - start
    assert model.names == ["m"]
    if where == "text":
        assert model.unused["m"]["name"] == "x" * size
    assert elapsed < 8.0, f"{elapsed:.1f} s for a 64 MB token"


@pytest.mark.parametrize("where", ["comment", "text"])
def test_a_64_mb_token_beside_a_name_with_colons_parses_in_linear_time(tmp_path, where):
    """A file with '::' names is parsed a second time, without namespace processing (pyexpat, which
    hands expat 1 MiB at a time): its comments are removed first, so a huge one costs no quadratic
    rescanning (measured 15.8 s for 64 MB before, 1.8 s now)."""
    size = 64 << 20
    path = tmp_path / "huge.osim"
    token = b"<!--" + b"a" * size + b"-->" if where == "comment" else b"<name>" + b"x" * size + b"</name>"
    after = b"<HuntCrossleyForce::ContactParametersSet/>"
    path.write_bytes(MUSCLE.format(inside="@", after="#").encode().replace(b"@", token).replace(b"#", after))
    start = time.perf_counter()
    model = read_osim(path)
    elapsed = time.perf_counter() - start
    assert model.names == ["m"] and ("HuntCrossleyForce::ContactParametersSet", ) == tuple(t for _, t in model.skipped)
    assert elapsed < 8.0, f"{elapsed:.1f} s for a 64 MB token"


def test_an_unclosed_comment_beside_a_name_with_colons_is_malformed(tmp_path):
    path = _osim(tmp_path, after="<A::B/>\n<!-- never closed")
    with pytest.raises(FileFormatError, match=r"malformed XML \(a comment opened at line 3 is not closed\)"):
        read_osim(path)


def test_a_file_over_the_size_limit_is_refused_before_reading(tmp_path, monkeypatch):
    monkeypatch.setattr(_xml, "MAX_XML_BYTES", 1000)
    path = _osim(tmp_path, inside="<!--" + "a" * 2000 + "-->")
    with pytest.raises(FileFormatError, match=r"larger than .* GiB"):
        read_osim(path)


def test_deep_nesting_is_read_not_a_recursion_error(tmp_path):
    nested = "<G>" * 1100 + "</G>" * 1100
    model = read_osim(_osim(tmp_path, after=nested))
    assert model.names == ["m"] and float(model["m"].max_isometric_force) == 1200.0
    deeper = "<G>" * 100_000 + "<Thelen2003Muscle name='deep'/>" + "</G>" * 100_000
    assert read_osim(_osim(tmp_path, after=deeper)).names == ["m", "deep"]


def test_messages_quote_at_most_a_short_excerpt(tmp_path):
    path = _osim(tmp_path, inside="<max_isometric_force>" + "x" * 100_000 + "</max_isometric_force>")
    with pytest.raises(FileFormatError) as ei:
        read_osim(path)
    msg = str(ei.value)
    assert len(msg) < 400 and "100000 characters" in msg


# -- numbers are ASCII decimal only -----------------------------------------------------------------
@pytest.mark.parametrize(
    "name, problem",
    [
        ("underscore_number.osim", "<max_isometric_force>: value '1_000' is not a number (ASCII decimal only"),
        ("nonascii_digits.osim", "<max_isometric_force>: value '١٢٠٠' is not a number (ASCII decimal only"),
        ("nonascii_version.osim", "<OpenSimDocument Version='٤٠٠٠٠'> is not an integer"),
        ("property_with_child.osim", "<max_isometric_force>: holds a child element <value> instead of a value"),
    ],
)
def test_broken_models(name, problem):
    msg = assert_broken(read_osim, name, problem)
    if "bad_muscle" in (BROKEN / name).read_text(encoding="utf-8"):
        assert "muscle 'bad_muscle'" in msg


@pytest.mark.parametrize(
    "name, problem",
    [
        ("controls_underscore_time.xml", "node 1 <t>: value '1_0' is not a number (ASCII decimal only"),
        ("controls_value_with_child.xml", "node 1 <value>: holds a child element <v> instead of a value"),
        ("controls_close_knots.xml", "control 'TRIlong.excitation' (ControlLinear): Signal.linear: the polynomial"),
    ],
)
def test_broken_controls(name, problem):
    assert_broken(read_controls, name, problem)


def test_a_property_holding_elements_in_the_defaults_block(tmp_path):
    text = (MUSCLE.format(inside="", after="")
            .replace("<ForceSet>", "<ForceSet><defaults><Thelen2003Muscle name='default'>"
                                   "<Flen><x>2</x></Flen></Thelen2003Muscle></defaults>"))
    path = tmp_path / "d.osim"
    path.write_text(text)
    with pytest.raises(FileFormatError, match=r"<defaults> Thelen2003Muscle \(used by muscle 'm'\): <Flen>: holds a child"):
        read_osim(path)


def test_other_properties_holding_elements_are_still_read_as_before(tmp_path):
    """A GeometryPath (or any object the model does not use) holds elements by nature."""
    model = read_osim(_osim(tmp_path, inside="<max_isometric_force>1200</max_isometric_force>"
                                             "<GeometryPath><PathPointSet/></GeometryPath>"))
    assert float(model["m"].max_isometric_force) == 1200.0 and "GeometryPath" not in model.unused["m"]


def test_a_non_finite_control_constant_is_a_file_format_error(tmp_path):
    """A ControlConstant of inf raised ValueError from Signal.constant (found by the property tests)."""
    path = tmp_path / "c.xml"
    path.write_text('<OpenSimDocument Version="40000"><ControlSet><objects><ControlConstant name="r.excitation">'
                    "<value> inf </value></ControlConstant></objects></ControlSet></OpenSimDocument>")
    with pytest.raises(FileFormatError, match=r"control 'r.excitation' \(ControlConstant\): <value> inf is not finite"):
        read_controls(path)
