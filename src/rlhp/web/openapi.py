"""The OpenAPI 3 description of the labelling server's API (served at ``/openapi.json``)."""

from __future__ import annotations

from typing import Any

from rlhp.feedback import TWO_CLIP_ANSWERS

_MAX_ID = 2**63 - 1
_LABELLER = {
    "type": "string",
    "pattern": "^[A-Za-z0-9_.@+ -]{1,64}$",
    "minLength": 1,
    "maxLength": 64,
    "description": "who answers (a name or an anonymous id); recorded with every label",
}


def _error(description: str) -> dict[str, Any]:
    return {
        "description": description,
        "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}},
    }


def _json(description: str, ref: str) -> dict[str, Any]:
    return {
        "description": description,
        "content": {"application/json": {"schema": {"$ref": f"#/components/schemas/{ref}"}}},
    }


_NULLABLE_INT = {"type": "integer", "nullable": True}

_SCHEMAS: dict[str, Any] = {
    "Error": {
        "type": "object",
        "required": ["error"],
        "properties": {"error": {"type": "string"}},
    },
    "Clip": {
        "type": "object",
        "description": "a JPEG sprite sheet: `frames` tiles of width×height, `columns` per row",
        "required": ["name", "url", "segment_id", "frames", "fps", "width", "height", "columns"],
        "properties": {
            "name": {"type": "string"},
            "url": {"type": "string"},
            "segment_id": {"type": "integer"},
            "frames": {"type": "integer", "minimum": 1},
            "fps": {"type": "number"},
            "width": {"type": "integer"},
            "height": {"type": "integer"},
            "columns": {"type": "integer"},
            "kind": {"type": "string", "enum": ["render", "pixels", "plot"]},
            "env_step": {"type": "integer"},
        },
    },
    "Pair": {
        "type": "object",
        "required": ["query_id", "left", "right"],
        "properties": {
            "query_id": {"type": "integer"},
            "left": {"$ref": "#/components/schemas/Clip"},
            "right": {"$ref": "#/components/schemas/Clip"},
            "answers_wanted": {"type": "integer"},
            "lease_seconds": {"type": "number"},
        },
    },
    "Answer": {
        "type": "object",
        "required": ["query_id", "judgement", "labeller"],
        "additionalProperties": False,
        "properties": {
            "query_id": {"type": "integer", "minimum": 1, "maximum": _MAX_ID},
            "judgement": {"type": "string", "enum": list(TWO_CLIP_ANSWERS)},
            "labeller": _LABELLER,
        },
    },
    "Label": {
        "type": "object",
        "required": ["label_id", "query_id", "judgement", "labeller"],
        "properties": {
            "label_id": {"type": "integer"},
            "query_id": {"type": "integer"},
            "judgement": {"type": "string", "enum": list(TWO_CLIP_ANSWERS)},
            "labeller": {"type": "string"},
            "created": {"type": "number"},
        },
    },
    "Status": {
        "type": "object",
        "required": ["labels", "pending_queries", "instructions"],
        "properties": {
            "env_id": {"type": "string", "nullable": True},
            "labels": {"type": "integer"},
            "your_labels": _NULLABLE_INT,
            "labels_due": _NULLABLE_INT,
            "labels_budget": _NULLABLE_INT,
            "env_steps": _NULLABLE_INT,
            "pending_queries": {"type": "integer"},
            "active_leases": {"type": "integer"},
            "reward_model": {
                "type": "object",
                "nullable": True,
                "properties": {
                    "version": {"type": "integer"},
                    "n_labels": {"type": "integer"},
                    "val_accuracy": {"type": "number", "nullable": True},
                },
            },
            "policy_clip": {"allOf": [{"$ref": "#/components/schemas/Clip"}], "nullable": True},
            "instructions": {"type": "string"},
            "lease_seconds": {"type": "number"},
            "you": {
                "type": "string",
                "nullable": True,
                "description": "The invited labeller this request's token belongs to (null for "
                "the run's own token, with which the page sends a typed name).",
            },
            "labellers": {
                "type": "array",
                "description": "Each labeller's labels and, with several labellers, the newest "
                "reward version's agreement with them and their estimated error rate.",
                "items": {
                    "type": "object",
                    "properties": {
                        "labeller": {"type": "string"},
                        "labels": {"type": "integer"},
                        "agreement": {"type": "number", "nullable": True},
                        "error_rate": {"type": "number", "nullable": True},
                    },
                },
            },
        },
    },
}

_UNAUTHORISED = _error("no valid access token")


def openapi_spec() -> dict[str, Any]:
    """The API description as a JSON-ready dict."""
    labeller_param = {"name": "labeller", "in": "query", "schema": _LABELLER}
    return {
        "openapi": "3.0.3",
        "info": {
            "title": "rlhp labelling API",
            "version": "1",
            "description": (
                "Pairs of clips for people to compare, and their judgements (Christiano et al. "
                "2017). Every request needs the run's access token."
            ),
        },
        "security": [{"tokenHeader": []}, {"tokenQuery": []}],
        "components": {
            "securitySchemes": {
                "tokenHeader": {"type": "apiKey", "in": "header", "name": "X-Rlhp-Token"},
                "tokenQuery": {"type": "apiKey", "in": "query", "name": "token"},
            },
            "schemas": _SCHEMAS,
        },
        "paths": {
            "/api/next": {
                "get": {
                    "operationId": "nextQuery",
                    "summary": "Lease the next pair of clips to this labeller",
                    "description": (
                        "The query stays with the labeller for `lease_seconds`; a labeller who "
                        "holds a live lease gets the same query again."
                    ),
                    "parameters": [{**labeller_param, "required": True}],
                    "responses": {
                        "200": _json("a pair to judge", "Pair"),
                        "204": {"description": "no query is waiting"},
                        "401": _UNAUTHORISED,
                        "422": _error("bad labeller"),
                    },
                }
            },
            "/api/label": {
                "post": {
                    "operationId": "addLabel",
                    "summary": "Answer a leased query",
                    "description": (
                        "The label is committed to the store before the response. Answering "
                        "the same query the same way again returns the same label."
                    ),
                    "requestBody": {
                        "required": True,
                        "content": {
                            "application/json": {"schema": {"$ref": "#/components/schemas/Answer"}}
                        },
                    },
                    "responses": {
                        "200": _json("the stored label", "Label"),
                        "400": _error("the body is not JSON"),
                        "401": _UNAUTHORISED,
                        "404": _error("unknown query"),
                        "409": _error("already answered, or not leased to this labeller"),
                        "411": _error("no Content-Length"),
                        "413": _error("the body is too large"),
                        "415": _error("not application/json"),
                        "422": _error("the answer does not fit the schema"),
                    },
                }
            },
            "/api/undo": {
                "post": {
                    "operationId": "undoLabel",
                    "summary": "Take back your own last answer (within 30 s)",
                    "description": (
                        "The label is deleted and its query leased to you again, so that the "
                        "next /api/next shows it once more."
                    ),
                    "requestBody": {
                        "required": True,
                        "content": {
                            "application/json": {
                                "schema": {
                                    "type": "object",
                                    "required": ["label_id"],
                                    "additionalProperties": False,
                                    "properties": {
                                        "label_id": {"type": "integer", "minimum": 1},
                                        "labeller": {"type": "string"},
                                    },
                                }
                            }
                        },
                    },
                    "responses": {
                        "200": {
                            "description": "taken back",
                            "content": {
                                "application/json": {
                                    "schema": {
                                        "type": "object",
                                        "properties": {
                                            "label_id": {"type": "integer"},
                                            "query_id": {"type": "integer"},
                                        },
                                    }
                                }
                            },
                        },
                        "400": _error("the body is not JSON"),
                        "401": _UNAUTHORISED,
                        "409": _error("not your label, or older than the undo window"),
                        "411": _error("no Content-Length"),
                        "413": _error("the body is too large"),
                        "415": _error("not application/json"),
                        "422": _error("the request does not fit the schema"),
                    },
                }
            },
            "/api/status": {
                "get": {
                    "operationId": "status",
                    "summary": "Progress of the run, the policy's clip and the instructions",
                    "parameters": [{**labeller_param, "required": False}],
                    "responses": {
                        "200": _json("the run's progress", "Status"),
                        "401": _UNAUTHORISED,
                        "422": _error("bad labeller"),
                    },
                }
            },
            "/clips/{name}": {
                "get": {
                    "operationId": "clip",
                    "summary": "A rendered clip (a JPEG sprite sheet) or its JSON description",
                    "parameters": [
                        {
                            "name": "name",
                            "in": "path",
                            "required": True,
                            "schema": {"type": "string"},
                        }
                    ],
                    "responses": {
                        "200": {
                            "description": "the clip",
                            "content": {
                                "image/jpeg": {"schema": {"type": "string", "format": "binary"}},
                                "application/json": {
                                    "schema": {"$ref": "#/components/schemas/Clip"}
                                },
                            },
                        },
                        "401": _UNAUTHORISED,
                        "404": _error("no such clip"),
                    },
                }
            },
            "/openapi.json": {
                "get": {
                    "operationId": "openapi",
                    "summary": "This description",
                    "responses": {
                        "200": {
                            "description": "OpenAPI 3",
                            "content": {"application/json": {"schema": {"type": "object"}}},
                        },
                        "401": _UNAUTHORISED,
                    },
                }
            },
        },
    }
