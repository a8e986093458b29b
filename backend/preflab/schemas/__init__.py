"""The wire contracts: request and response models of both HTTP APIs, in families per
resource (``*In`` / ``*Out``, ``StudyCreate`` ...).

Below the services and the API: services build and return these models, the
API's routes declare them as their bodies and answers, and the front end's
TypeScript types are generated from the OpenAPI document they make.
"""
