{
  "openapi": "3.1.0",
  "info": {
    "title": "b2f HIT server: participant API",
    "version": "1",
    "description": "The JSON API the participant's pages use (docs/participant_api.md has the rules in prose). Every POST needs the participant's CSRF token in X-CSRF-Token and a JSON object body. Success: {ok: true, ...}; every refusal: {ok: false, error: CODE, message: TEXT}. A refused request stores nothing (except the phone refusal, which logs a refusals row and deletes the provisional allocation). 5xx or no answer means: retry with the same body. This file is YAML written in its JSON-compatible style, so the server reads it with the standard library and serves it at /api/openapi.json."
  },
  "paths": {
    "/api/openapi.json": {
      "get": {
        "operationId": "openapi",
        "summary": "This description, as JSON",
        "responses": {
          "200": {
            "description": "the OpenAPI document",
            "content": {
              "application/json": {
                "schema": {
                  "type": "object",
                  "required": [
                    "openapi",
                    "paths"
                  ]
                }
              }
            }
          },
          "404": {
            "description": "not_found: the file is missing (a server installed without its docs/ folder)",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/Error"
                }
              }
            }
          }
        }
      }
    },
    "/api/s/{token}/state": {
      "parameters": [
        {
          "$ref": "#/components/parameters/token"
        }
      ],
      "get": {
        "operationId": "state",
        "summary": "The participant's state, trials and CSRF token",
        "responses": {
          "200": {
            "description": "the state",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/State"
                }
              }
            }
          },
          "403": {
            "$ref": "#/components/responses/Forbidden"
          },
          "404": {
            "$ref": "#/components/responses/UnknownParticipant"
          }
        }
      }
    },
    "/api/s/{token}/device": {
      "parameters": [
        {
          "$ref": "#/components/parameters/token"
        }
      ],
      "post": {
        "operationId": "device",
        "summary": "Device check: the viewport must be at least min_viewport",
        "description": "Moves allocated -> checked. 403 phone deletes the provisional allocation (its slot is free at once) and logs a refusals row.",
        "parameters": [
          {
            "$ref": "#/components/parameters/csrf"
          }
        ],
        "requestBody": {
          "required": true,
          "content": {
            "application/json": {
              "schema": {
                "$ref": "#/components/schemas/DeviceRequest"
              }
            }
          }
        },
        "responses": {
          "200": {
            "description": "passed (or already passed)",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/Next"
                }
              }
            }
          },
          "400": {
            "$ref": "#/components/responses/InvalidJson"
          },
          "403": {
            "$ref": "#/components/responses/Forbidden"
          },
          "404": {
            "$ref": "#/components/responses/UnknownParticipant"
          },
          "422": {
            "$ref": "#/components/responses/Unprocessable"
          }
        }
      }
    },
    "/api/s/{token}/consent": {
      "parameters": [
        {
          "$ref": "#/components/parameters/token"
        }
      ],
      "post": {
        "operationId": "consent",
        "summary": "Consent (true) or decline (false, final)",
        "description": "checked -> consented, or -> declined.",
        "parameters": [
          {
            "$ref": "#/components/parameters/csrf"
          }
        ],
        "requestBody": {
          "required": true,
          "content": {
            "application/json": {
              "schema": {
                "$ref": "#/components/schemas/ConsentRequest"
              }
            }
          }
        },
        "responses": {
          "200": {
            "description": "recorded",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/Next"
                }
              }
            }
          },
          "400": {
            "$ref": "#/components/responses/InvalidJson"
          },
          "403": {
            "$ref": "#/components/responses/Forbidden"
          },
          "404": {
            "$ref": "#/components/responses/UnknownParticipant"
          },
          "409": {
            "$ref": "#/components/responses/Conflict"
          },
          "422": {
            "$ref": "#/components/responses/Unprocessable"
          }
        }
      }
    },
    "/api/s/{token}/start": {
      "parameters": [
        {
          "$ref": "#/components/parameters/token"
        }
      ],
      "post": {
        "operationId": "start",
        "summary": "Start the trials after the practice",
        "description": "consented -> started; the server records its receipt time (the trials' clock of the timing rule). The body may carry the practice's events (\"events\": [...], trial 0, as in the batch form of POST /events).",
        "parameters": [
          {
            "$ref": "#/components/parameters/csrf"
          }
        ],
        "requestBody": {
          "required": true,
          "content": {
            "application/json": {
              "schema": {
                "$ref": "#/components/schemas/StartRequest"
              }
            }
          }
        },
        "responses": {
          "200": {
            "description": "started (or already started)",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/Next"
                }
              }
            }
          },
          "400": {
            "$ref": "#/components/responses/InvalidJson"
          },
          "403": {
            "$ref": "#/components/responses/Forbidden"
          },
          "404": {
            "$ref": "#/components/responses/UnknownParticipant"
          },
          "409": {
            "$ref": "#/components/responses/Conflict"
          },
          "422": {
            "$ref": "#/components/responses/Unprocessable"
          }
        }
      }
    },
    "/api/s/{token}/events": {
      "parameters": [
        {
          "$ref": "#/components/parameters/token"
        }
      ],
      "post": {
        "operationId": "events",
        "summary": "One viewing event, or several together (idempotent by key)",
        "description": "An ended event needs data.covered and data.wall_ms; it is a full viewing when covered >= 0.9 and wall_ms >= 0.95 x duration. The batch form {\"events\": [...]} stores 1 to 20 events (no problem event) in order in one transaction; each item is idempotent as in the single form.",
        "parameters": [
          {
            "$ref": "#/components/parameters/csrf"
          }
        ],
        "requestBody": {
          "required": true,
          "content": {
            "application/json": {
              "schema": {
                "$ref": "#/components/schemas/EventsRequest"
              }
            }
          }
        },
        "responses": {
          "200": {
            "description": "stored, or a retry of a stored event (duplicate true)",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/EventsReply"
                }
              }
            }
          },
          "400": {
            "$ref": "#/components/responses/InvalidJson"
          },
          "403": {
            "$ref": "#/components/responses/Forbidden"
          },
          "404": {
            "$ref": "#/components/responses/UnknownParticipant"
          },
          "409": {
            "$ref": "#/components/responses/Conflict"
          },
          "422": {
            "$ref": "#/components/responses/Unprocessable"
          }
        }
      }
    },
    "/api/s/{token}/answers": {
      "parameters": [
        {
          "$ref": "#/components/parameters/token"
        }
      ],
      "post": {
        "operationId": "answers",
        "summary": "One answer, or one trial's answers together (idempotent by key, and by trial+question+response)",
        "description": "The server counts plays itself. A retry answers 200 with duplicate true and stores nothing. The batch form {\"answers\": [...]} carries one trial's answers (1 to one per question, distinct questions and keys) and is all or nothing: stored in one transaction, or refused as a whole; each item is idempotent as in the single form, so a resent batch answers 200 and one that repeats some items stores only the new ones (201). A batch may carry the trial's viewing events (\"events\": [...], as in POST /events), stored first in their own transaction: the page sends a trial's plays, its ended and its answers in this one request.",
        "parameters": [
          {
            "$ref": "#/components/parameters/csrf"
          }
        ],
        "requestBody": {
          "required": true,
          "content": {
            "application/json": {
              "schema": {
                "$ref": "#/components/schemas/AnswersRequest"
              }
            }
          }
        },
        "responses": {
          "200": {
            "description": "a retry of stored answers (duplicate true)",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/AnswersReply"
                }
              }
            }
          },
          "201": {
            "description": "stored (in a batch: at least one item new)",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/AnswersReply"
                }
              }
            }
          },
          "400": {
            "$ref": "#/components/responses/InvalidJson"
          },
          "403": {
            "$ref": "#/components/responses/Forbidden"
          },
          "404": {
            "$ref": "#/components/responses/UnknownParticipant"
          },
          "409": {
            "$ref": "#/components/responses/Conflict"
          },
          "422": {
            "$ref": "#/components/responses/Unprocessable"
          }
        }
      }
    },
    "/api/s/{token}/complete": {
      "parameters": [
        {
          "$ref": "#/components/parameters/token"
        }
      ],
      "post": {
        "operationId": "complete",
        "summary": "Complete once the server holds every answer (idempotent)",
        "description": "started -> completed.",
        "parameters": [
          {
            "$ref": "#/components/parameters/csrf"
          }
        ],
        "requestBody": {
          "required": true,
          "content": {
            "application/json": {
              "schema": {
                "$ref": "#/components/schemas/Empty"
              }
            }
          }
        },
        "responses": {
          "200": {
            "description": "completed",
            "content": {
              "application/json": {
                "schema": {
                  "$ref": "#/components/schemas/Next"
                }
              }
            }
          },
          "400": {
            "$ref": "#/components/responses/InvalidJson"
          },
          "403": {
            "$ref": "#/components/responses/Forbidden"
          },
          "404": {
            "$ref": "#/components/responses/UnknownParticipant"
          },
          "409": {
            "$ref": "#/components/responses/Conflict"
          }
        }
      }
    }
  },
  "components": {
    "parameters": {
      "token": {
        "name": "token",
        "in": "path",
        "required": true,
        "description": "the participant's signed token from the entry redirect",
        "schema": {
          "type": "string",
          "minLength": 1,
          "pattern": "^[A-Za-z0-9_.-]+$"
        }
      },
      "csrf": {
        "name": "X-CSRF-Token",
        "in": "header",
        "required": true,
        "description": "csrf_token from GET state (or the page's data-csrf)",
        "schema": {
          "type": "string",
          "minLength": 1
        }
      }
    },
    "responses": {
      "InvalidJson": {
        "description": "invalid_json: the body is not a JSON object",
        "content": {
          "application/json": {
            "schema": {
              "$ref": "#/components/schemas/Error"
            }
          }
        }
      },
      "Forbidden": {
        "description": "bad_token (altered token), csrf (missing or wrong CSRF token), phone (a refused phone or tablet)",
        "content": {
          "application/json": {
            "schema": {
              "$ref": "#/components/schemas/Error"
            }
          }
        }
      },
      "UnknownParticipant": {
        "description": "unknown_participant",
        "content": {
          "application/json": {
            "schema": {
              "$ref": "#/components/schemas/Error"
            }
          }
        }
      },
      "Conflict": {
        "description": "wrong_step, not_started, already_completed, trial_order, not_viewed, conflict, incomplete",
        "content": {
          "application/json": {
            "schema": {
              "$ref": "#/components/schemas/Error"
            }
          }
        }
      },
      "Unprocessable": {
        "description": "invalid_field, out_of_range, unknown_question, too_small",
        "content": {
          "application/json": {
            "schema": {
              "$ref": "#/components/schemas/Error"
            }
          }
        }
      }
    },
    "schemas": {
      "Error": {
        "type": "object",
        "additionalProperties": false,
        "required": [
          "ok",
          "error",
          "message"
        ],
        "properties": {
          "ok": {
            "const": false
          },
          "error": {
            "type": "string",
            "enum": [
              "invalid_json",
              "bad_token",
              "csrf",
              "phone",
              "unknown_participant",
              "wrong_step",
              "not_started",
              "already_completed",
              "trial_order",
              "not_viewed",
              "conflict",
              "incomplete",
              "invalid_field",
              "out_of_range",
              "unknown_question",
              "too_small",
              "busy",
              "bad_request",
              "not_found",
              "method_not_allowed",
              "too_large",
              "server_error",
              "http_error",
              "session_ended",
              "pilot_link"
            ]
          },
          "message": {
            "type": "string",
            "minLength": 1
          }
        },
        "description": "Every refusal. error is a stable code (docs/participant_api.md); bad_request, not_found, method_not_allowed, too_large, server_error and http_error are the HTTP layer's own answers under /api/ (a 5xx means: retry with the same body)."
      },
      "Next": {
        "type": "object",
        "additionalProperties": false,
        "required": [
          "ok",
          "next"
        ],
        "properties": {
          "ok": {
            "const": true
          },
          "next": {
            "type": "string",
            "description": "URL of the participant's current page"
          }
        }
      },
      "Empty": {
        "type": "object",
        "description": "any JSON object (its content is ignored); {} is usual"
      },
      "DeviceRequest": {
        "type": "object",
        "required": [
          "width",
          "height"
        ],
        "properties": {
          "width": {
            "type": "integer",
            "minimum": 1,
            "maximum": 99999
          },
          "height": {
            "type": "integer",
            "minimum": 1,
            "maximum": 99999
          },
          "mobile": {
            "type": "boolean"
          },
          "touch": {
            "type": "boolean"
          }
        }
      },
      "ConsentRequest": {
        "type": "object",
        "required": [
          "agree"
        ],
        "properties": {
          "agree": {
            "type": "boolean"
          }
        }
      },
      "EventRequest": {
        "type": "object",
        "required": [
          "trial",
          "type",
          "key"
        ],
        "properties": {
          "trial": {
            "type": "integer",
            "minimum": 0,
            "description": "0 = practice / outside a trial; at most the number of trials"
          },
          "type": {
            "type": "string",
            "enum": [
              "play",
              "ended",
              "stall",
              "blur",
              "focus",
              "error",
              "practice",
              "video_failed",
              "viewport",
              "problem"
            ]
          },
          "key": {
            "type": "string",
            "pattern": "^[A-Za-z0-9_-]{8,64}$",
            "description": "idempotency key, 8-64 characters of A-Z a-z 0-9 _ -"
          },
          "data": {
            "type": "object",
            "description": "a small object (at most 2000 characters); ended needs covered (0-1) and wall_ms; problem needs reason (1-300 characters)",
            "properties": {
              "covered": {
                "type": "number",
                "minimum": 0,
                "maximum": 1,
                "description": "fraction of the timeline seen (ended)"
              },
              "wall_ms": {
                "type": "number",
                "minimum": 0
              },
              "reason": {
                "type": "string",
                "minLength": 1,
                "maxLength": 300,
                "description": "what is wrong with the video (problem)"
              }
            }
          }
        }
      },
      "EventReply": {
        "type": "object",
        "additionalProperties": false,
        "required": [
          "ok",
          "duplicate",
          "full_view"
        ],
        "properties": {
          "ok": {
            "const": true
          },
          "duplicate": {
            "type": "boolean"
          },
          "full_view": {
            "type": "boolean"
          },
          "ended": {
            "const": true,
            "description": "the server ended the session early (failed checks or problem reports): GET state for the page"
          }
        }
      },
      "AnswerRequest": {
        "type": "object",
        "required": [
          "trial",
          "question",
          "response",
          "rt_ms",
          "key"
        ],
        "properties": {
          "trial": {
            "type": "integer",
            "minimum": 1
          },
          "question": {
            "type": "string",
            "description": "one of the study's question ids (GET state)"
          },
          "response": {
            "type": "string",
            "enum": [
              "strongly_a",
              "slightly_a",
              "no_difference",
              "slightly_b",
              "strongly_b"
            ]
          },
          "rt_ms": {
            "type": "integer",
            "minimum": 0,
            "maximum": 3600000
          },
          "key": {
            "type": "string",
            "pattern": "^[A-Za-z0-9_-]{8,64}$",
            "description": "idempotency key, 8-64 characters of A-Z a-z 0-9 _ -"
          }
        }
      },
      "AnswerReply": {
        "type": "object",
        "additionalProperties": false,
        "required": [
          "ok",
          "duplicate",
          "trial",
          "question",
          "plays"
        ],
        "properties": {
          "ok": {
            "const": true
          },
          "duplicate": {
            "type": "boolean"
          },
          "trial": {
            "type": "integer",
            "minimum": 1
          },
          "question": {
            "type": "string"
          },
          "plays": {
            "type": "integer",
            "minimum": 1
          },
          "ended": {
            "const": true,
            "description": "the server ended the session early (failed checks or problem reports): GET state for the page"
          }
        }
      },
      "Video": {
        "type": "object",
        "required": [
          "video",
          "poster",
          "duration_s",
          "width",
          "height"
        ],
        "properties": {
          "video": {
            "type": "string"
          },
          "poster": {
            "type": [
              "string",
              "null"
            ]
          },
          "duration_s": {
            "type": "number",
            "exclusiveMinimum": 0
          },
          "width": {
            "type": "integer",
            "minimum": 1
          },
          "height": {
            "type": "integer",
            "minimum": 1
          }
        }
      },
      "State": {
        "type": "object",
        "additionalProperties": false,
        "required": [
          "ok",
          "status",
          "page",
          "csrf_token",
          "questions",
          "scale",
          "practice",
          "trials",
          "answered",
          "next_trial",
          "min_viewport"
        ],
        "properties": {
          "ok": {
            "const": true
          },
          "status": {
            "type": "string",
            "enum": [
              "allocated",
              "checked",
              "consented",
              "started",
              "completed",
              "submitted",
              "credited",
              "declined",
              "refused",
              "ended"
            ]
          },
          "page": {
            "type": "string"
          },
          "csrf_token": {
            "type": "string",
            "minLength": 1
          },
          "questions": {
            "type": "array",
            "minItems": 1,
            "items": {
              "type": "object",
              "additionalProperties": false,
              "required": [
                "id",
                "text"
              ],
              "properties": {
                "id": {
                  "type": "string"
                },
                "text": {
                  "type": "string"
                }
              }
            }
          },
          "scale": {
            "type": "array",
            "minItems": 5,
            "maxItems": 5,
            "items": {
              "type": "object",
              "additionalProperties": false,
              "required": [
                "value",
                "label"
              ],
              "properties": {
                "value": {
                  "type": "string",
                  "enum": [
                    "strongly_a",
                    "slightly_a",
                    "no_difference",
                    "slightly_b",
                    "strongly_b"
                  ]
                },
                "label": {
                  "type": "string"
                }
              }
            }
          },
          "practice": {
            "$ref": "#/components/schemas/Video"
          },
          "trials": {
            "type": "array",
            "items": {
              "allOf": [
                {
                  "$ref": "#/components/schemas/Video"
                },
                {
                  "type": "object",
                  "required": [
                    "trial"
                  ],
                  "properties": {
                    "trial": {
                      "type": "integer",
                      "minimum": 1
                    }
                  }
                }
              ]
            }
          },
          "answered": {
            "type": "object",
            "description": "trial position (as a string) -> {question: response}",
            "additionalProperties": {
              "type": "object",
              "additionalProperties": {
                "type": "string",
                "enum": [
                  "strongly_a",
                  "slightly_a",
                  "no_difference",
                  "slightly_b",
                  "strongly_b"
                ]
              }
            }
          },
          "next_trial": {
            "type": [
              "integer",
              "null"
            ],
            "minimum": 1
          },
          "min_viewport": {
            "type": "array",
            "items": {
              "type": "integer",
              "minimum": 1
            },
            "minItems": 2,
            "maxItems": 2
          }
        }
      },
      "AnswerBatchRequest": {
        "type": "object",
        "required": [
          "answers"
        ],
        "properties": {
          "answers": {
            "type": "array",
            "minItems": 1,
            "maxItems": 20,
            "items": {
              "$ref": "#/components/schemas/AnswerRequest"
            },
            "description": "one trial's answers: the same trial, distinct questions and keys"
          },
          "events": {
            "type": "array",
            "minItems": 1,
            "maxItems": 20,
            "items": {
              "$ref": "#/components/schemas/EventRequest"
            },
            "description": "the trial's viewing events (all of the answers' trial, no problem event), stored first in their own transaction, so they are kept when the answers are refused"
          }
        }
      },
      "AnswerBatchReply": {
        "type": "object",
        "additionalProperties": false,
        "required": [
          "ok",
          "duplicate",
          "answers"
        ],
        "properties": {
          "ok": {
            "const": true
          },
          "duplicate": {
            "type": "boolean",
            "description": "true when every item was a retry"
          },
          "answers": {
            "type": "array",
            "minItems": 1,
            "items": {
              "type": "object",
              "additionalProperties": false,
              "required": [
                "duplicate",
                "trial",
                "question",
                "plays"
              ],
              "properties": {
                "duplicate": {
                  "type": "boolean"
                },
                "trial": {
                  "type": "integer",
                  "minimum": 1
                },
                "question": {
                  "type": "string"
                },
                "plays": {
                  "type": "integer",
                  "minimum": 1
                }
              }
            }
          },
          "ended": {
            "const": true,
            "description": "the server ended the session early (failed checks or problem reports): GET state for the page"
          },
          "events": {
            "type": "array",
            "minItems": 1,
            "items": {
              "$ref": "#/components/schemas/EventAck"
            },
            "description": "present when the request carried events"
          }
        }
      },
      "AnswersRequest": {
        "description": "one answer, or one trial's answers together (the batch form)",
        "anyOf": [
          {
            "$ref": "#/components/schemas/AnswerRequest"
          },
          {
            "$ref": "#/components/schemas/AnswerBatchRequest"
          }
        ]
      },
      "AnswersReply": {
        "description": "the reply of the single form, or of the batch form",
        "oneOf": [
          {
            "$ref": "#/components/schemas/AnswerReply"
          },
          {
            "$ref": "#/components/schemas/AnswerBatchReply"
          }
        ]
      },
      "EventAck": {
        "type": "object",
        "additionalProperties": false,
        "required": [
          "duplicate",
          "trial",
          "type",
          "full_view"
        ],
        "properties": {
          "duplicate": {
            "type": "boolean"
          },
          "trial": {
            "type": "integer",
            "minimum": 0
          },
          "type": {
            "type": "string"
          },
          "full_view": {
            "type": "boolean"
          }
        }
      },
      "EventBatchRequest": {
        "type": "object",
        "required": [
          "events"
        ],
        "properties": {
          "events": {
            "type": "array",
            "minItems": 1,
            "maxItems": 20,
            "items": {
              "$ref": "#/components/schemas/EventRequest"
            },
            "description": "events stored in order in one transaction, distinct keys, no problem event (a report is sent on its own); an ended event after a play of the same trial in the same list is timed on the server from when the trial became playable"
          }
        }
      },
      "EventBatchReply": {
        "type": "object",
        "additionalProperties": false,
        "required": [
          "ok",
          "duplicate",
          "events"
        ],
        "properties": {
          "ok": {
            "const": true
          },
          "duplicate": {
            "type": "boolean",
            "description": "true when every item was a retry"
          },
          "events": {
            "type": "array",
            "minItems": 1,
            "items": {
              "$ref": "#/components/schemas/EventAck"
            }
          },
          "ended": {
            "const": true,
            "description": "the server ended the session early (failed checks or problem reports): GET state for the page"
          }
        }
      },
      "EventsRequest": {
        "description": "one event, or several together (the batch form)",
        "anyOf": [
          {
            "$ref": "#/components/schemas/EventRequest"
          },
          {
            "$ref": "#/components/schemas/EventBatchRequest"
          }
        ]
      },
      "EventsReply": {
        "description": "the reply of the single form, or of the batch form",
        "oneOf": [
          {
            "$ref": "#/components/schemas/EventReply"
          },
          {
            "$ref": "#/components/schemas/EventBatchReply"
          }
        ]
      },
      "StartRequest": {
        "type": "object",
        "description": "{} or the practice's events (the page sends its play, ended and practice events here)",
        "properties": {
          "events": {
            "type": "array",
            "minItems": 1,
            "maxItems": 20,
            "items": {
              "$ref": "#/components/schemas/EventRequest"
            },
            "description": "the practice's events, all of trial 0, stored (idempotently, as in POST /events) before the move to started"
          }
        }
      }
    }
  }
}
