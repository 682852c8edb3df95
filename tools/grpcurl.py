#!/usr/bin/env python3
"""A grpcurl stand-in for the README tests: the subset of grpcurl's command line that README
uses, through server reflection only (no .proto files), with Python grpcio.

    grpcurl [-plaintext | -cacert FILE] [-H 'NAME: VALUE']... [-d JSON] ADDRESS list [SERVICE]
    grpcurl [-plaintext | -cacert FILE] [-H 'NAME: VALUE']... [-d JSON] ADDRESS SERVICE/METHOD

Descriptors come from grpcio-reflection's ProtoReflectionDescriptorDatabase, which speaks the
`grpc.reflection.v1alpha` protocol (as older grpcurl builds do), so a server that serves only
`v1` fails here. Requests are read as protobuf JSON (`-d`, default `{}`); answers are printed
as protobuf JSON with two-space indents, and an error as grpcurl prints it (`ERROR:`, `Code:`,
`Message:` on stderr) with exit status 64 + the code, as grpcurl does.

Installed with its dependencies by scripts/setup-grpc-client.sh (make setup runs it).
"""

import json
import sys

import grpc
from google.protobuf import descriptor_pool, json_format, message_factory
from grpc_reflection.v1alpha.proto_reflection_descriptor_database import (
    ProtoReflectionDescriptorDatabase,
)


class _Headers(
    grpc.UnaryUnaryClientInterceptor,
    grpc.UnaryStreamClientInterceptor,
    grpc.StreamUnaryClientInterceptor,
    grpc.StreamStreamClientInterceptor,
):
    """Adds the -H headers to every call, reflection included."""

    def __init__(self, headers):
        self.headers = headers

    def _details(self, details):
        metadata = list(details.metadata or []) + self.headers
        return details._replace(metadata=metadata)

    def intercept_unary_unary(self, continuation, details, request):
        return continuation(self._details(details), request)

    def intercept_unary_stream(self, continuation, details, request):
        return continuation(self._details(details), request)

    def intercept_stream_unary(self, continuation, details, requests):
        return continuation(self._details(details), requests)

    def intercept_stream_stream(self, continuation, details, requests):
        return continuation(self._details(details), requests)


def usage(message):
    print(f"grpcurl: {message}", file=sys.stderr)
    print(__doc__.split("\n\n")[1], file=sys.stderr)
    sys.exit(2)


def parse(argv):
    plaintext, cacert, headers, data, rest = False, None, [], None, []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == "-plaintext":
            plaintext = True
        elif a in ("-cacert", "-H", "-d"):
            if i + 1 >= len(argv):
                usage(f"{a} needs a value")
            value = argv[i + 1]
            i += 1
            if a == "-cacert":
                cacert = value
            elif a == "-d":
                data = value
            else:
                name, sep, val = value.partition(":")
                if not sep:
                    usage(f"-H {value!r}: expected 'NAME: VALUE'")
                headers.append((name.strip().lower(), val.strip()))
        elif a.startswith("-"):
            usage(f"unknown flag {a}")
        else:
            rest.append(a)
        i += 1
    if len(rest) < 2:
        usage("expected ADDRESS and a verb (list or SERVICE/METHOD)")
    return plaintext, cacert, headers, data, rest


def channel(address, plaintext, cacert, headers):
    if plaintext:
        ch = grpc.insecure_channel(address)
    else:
        roots = open(cacert, "rb").read() if cacert else None
        ch = grpc.secure_channel(address, grpc.ssl_channel_credentials(root_certificates=roots))
    return grpc.intercept_channel(ch, _Headers(headers)) if headers else ch


def fail(e):
    code = e.code()
    name = "".join(w.capitalize() for w in code.name.split("_"))
    print(f"ERROR:\n  Code: {name}\n  Message: {e.details()}", file=sys.stderr)
    sys.exit(64 + code.value[0])


def main(argv):
    plaintext, cacert, headers, data, rest = parse(argv)
    address, verb = rest[0], rest[1]
    ch = channel(address, plaintext, cacert, headers)
    db = ProtoReflectionDescriptorDatabase(ch)
    try:
        if verb == "list":
            if len(rest) > 2:
                pool = descriptor_pool.DescriptorPool(db)
                service = pool.FindServiceByName(rest[2])
                for m in service.methods:
                    print(f"{service.full_name}.{m.name}")
            else:
                for s in sorted(db.get_services()):
                    print(s)
            return
        service_name, sep, method_name = verb.rpartition("/")
        if not sep:
            service_name, _, method_name = verb.rpartition(".")
        pool = descriptor_pool.DescriptorPool(db)
        method = pool.FindServiceByName(service_name).FindMethodByName(method_name)
        if method is None:
            usage(f"service {service_name} has no method {method_name}")
        request_class = message_factory.GetMessageClass(method.input_type)
        response_class = message_factory.GetMessageClass(method.output_type)
        request = json_format.Parse(data or "{}", request_class())
        call = ch.unary_unary(
            f"/{service_name}/{method_name}",
            request_serializer=request_class.SerializeToString,
            response_deserializer=response_class.FromString,
        )
        response = call(request, timeout=60)
        print(json_format.MessageToJson(response, indent=2))
    except grpc.RpcError as e:
        fail(e)
    except json.JSONDecodeError as e:
        usage(f"-d: {e}")


if __name__ == "__main__":
    main(sys.argv[1:])
