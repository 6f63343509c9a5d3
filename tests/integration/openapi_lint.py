#!/usr/bin/env python3
"""Lints api/openapi.yaml for the mistakes a real OpenAPI 3.1 linter reports and the router
contract test (tests/unit/server/openapi_contract_test.cc) cannot see.

  python3 tests/integration/openapi_lint.py api/openapi.yaml

Checks, with Debian's python3-yaml only:
  - the file is YAML with no duplicate key in any mapping;
  - every Schema Object (components.schemas and every `schema:`, down through properties,
    items, allOf/anyOf/oneOf, ...) uses only JSON Schema 2020-12 and OpenAPI 3.1 keywords
    (or x- extensions). An unquoted comma in a flow mapping,
    `{type: number, description: Mean over trials, a fraction.}`, makes "a fraction." a key;
    Redocly CLI's `lint` reports it as 'Property `a fraction.` is not expected here'.
Exit 0 when clean, 1 with one line per problem, 2 on bad usage.
"""
import sys

import yaml

KEYWORDS = {
    # core
    "$schema", "$id", "$ref", "$anchor", "$dynamicRef", "$dynamicAnchor", "$vocabulary",
    "$comment", "$defs",
    # applicator, unevaluated
    "prefixItems", "items", "contains", "additionalProperties", "properties",
    "patternProperties", "dependentSchemas", "propertyNames", "if", "then", "else", "allOf",
    "anyOf", "oneOf", "not", "unevaluatedItems", "unevaluatedProperties",
    # validation
    "type", "const", "enum", "multipleOf", "maximum", "exclusiveMaximum", "minimum",
    "exclusiveMinimum", "maxLength", "minLength", "pattern", "maxItems", "minItems",
    "uniqueItems", "maxContains", "minContains", "maxProperties", "minProperties", "required",
    "dependentRequired",
    # meta-data, format, content
    "title", "description", "default", "deprecated", "readOnly", "writeOnly", "examples",
    "format", "contentEncoding", "contentMediaType", "contentSchema",
    # OpenAPI 3.1 additions to the Schema Object
    "discriminator", "xml", "externalDocs", "example",
}
ONE_SCHEMA = {"items", "contains", "additionalProperties", "propertyNames", "if", "then", "else",
              "not", "unevaluatedItems", "unevaluatedProperties", "contentSchema"}
SCHEMA_LISTS = {"prefixItems", "allOf", "anyOf", "oneOf"}
SCHEMA_MAPS = {"properties", "patternProperties", "dependentSchemas", "$defs"}


class StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses a mapping with a repeated key (PyYAML keeps the last)."""


def _mapping(loader, node, deep=False):
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping)


def check_schema(schema, where, problems):
    if isinstance(schema, bool):
        return
    if not isinstance(schema, dict):
        problems.append(f"{where}: a schema must be an object or a boolean")
        return
    for key, value in schema.items():
        at = f"{where}/{key}"
        if not isinstance(key, str) or (key not in KEYWORDS and not key.startswith("x-")):
            problems.append(f"{at}: property {key!r} is not expected in a Schema Object")
        elif key in ONE_SCHEMA:
            check_schema(value, at, problems)
        elif key in SCHEMA_LISTS:
            for i, s in enumerate(value if isinstance(value, list) else []):
                check_schema(s, f"{at}/{i}", problems)
        elif key in SCHEMA_MAPS:
            for name, s in (value.items() if isinstance(value, dict) else []):
                check_schema(s, f"{at}/{name}", problems)


def find_schemas(node, where, problems):
    """Every `schema:` value outside components.schemas (parameters, media types, headers)."""
    if isinstance(node, dict):
        for key, value in node.items():
            at = f"{where}/{key}"
            if key == "schema":
                check_schema(value, at, problems)
            elif key not in ("example", "examples"):
                find_schemas(value, at, problems)
    elif isinstance(node, list):
        for i, value in enumerate(node):
            find_schemas(value, f"{where}/{i}", problems)


def main(argv):
    if len(argv) != 2:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    try:
        with open(argv[1], encoding="utf-8") as f:
            doc = yaml.load(f, Loader=StrictLoader)
    except (OSError, yaml.YAMLError) as e:
        print(f"{argv[1]}: {e}")
        return 1
    problems = []
    if not isinstance(doc, dict) or not str(doc.get("openapi", "")).startswith("3.1"):
        problems.append("#/openapi: expected an OpenAPI 3.1 document")
        doc = doc if isinstance(doc, dict) else {}
    components = doc.get("components") or {}
    for name, schema in (components.get("schemas") or {}).items():
        check_schema(schema, f"#/components/schemas/{name}", problems)
    find_schemas({k: v for k, v in doc.items() if k != "components"}, "#", problems)
    find_schemas({k: v for k, v in components.items() if k != "schemas"}, "#/components",
                 problems)
    for p in problems:
        print(f"{argv[1]}: {p}")
    if not problems:
        print(f"{argv[1]}: ok, every Schema Object uses known keywords")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
