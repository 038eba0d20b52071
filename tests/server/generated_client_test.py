#!/usr/bin/python3
"""A client gpmap did not write: Python, generated from proto/gpmap/v1 at test time, sending
every RPC of MapService messages whose fields are filled at random (extreme and non-finite
numbers, huge repeated fields, odd strings and enum values, unset fields) and, now and then,
bytes that are no message at all, from several threads at once, to a real gpmapd.

What it asserts, for fixed seeds so that a failure reproduces:
- every call ends with a status a client can act on: OK or a specific code, never UNKNOWN, and
  INTERNAL only for bytes that do not parse as the request (gRPC's own answer, before gpmapd
  sees the call); every INVALID_ARGUMENT carries a message;
- gpmapd keeps serving throughout, its resident memory stays bounded, and after kill -9 it
  comes back on its data directory with every scan it had acknowledged.

Usage: generated_client_test.py GPMAPD PROTO_DIR [--calls N] [--threads T] [--seed S]
"""
import argparse
import atexit
import ctypes
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time


def generate(proto_dir, out_dir):
    subprocess.run(['protoc', '-I', proto_dir, '--python_out', out_dir,
                    os.path.join(proto_dir, 'gpmap', 'v1', 'map_service.proto')], check=True)
    sys.path.insert(0, out_dir)


# Every gpmapd started, killed when the test ends however it ends; a daemon whose test process is
# killed (ctest's timeout) gets SIGKILL from the kernel (PR_SET_PDEATHSIG; started from the main
# thread, which lives as long as the test).
DAEMONS = []
atexit.register(lambda: [daemon.kill() for daemon in DAEMONS if daemon.poll() is None])


def die_with_parent():
    PR_SET_PDEATHSIG = 1
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def start_daemon(binary, directory):
    port_file = os.path.join(directory, 'port')
    if os.path.exists(port_file):
        os.remove(port_file)
    log = open(os.path.join(directory, 'gpmapd.log'), 'ab')
    process = subprocess.Popen(
        [binary, '--listen', '127.0.0.1:0', '--data-dir', os.path.join(directory, 'data'),
         '--metrics-listen', 'none', '--port-file', port_file, '--log-level', 'warn'],
        stdout=log, stderr=log, preexec_fn=die_with_parent)
    DAEMONS.append(process)
    deadline = time.time() + 60
    while time.time() < deadline:
        if process.poll() is not None:
            sys.exit('gpmapd exited at start with %d' % process.returncode)
        port = open(port_file).read().strip() if os.path.exists(port_file) else ''
        if port:
            return process, port
        time.sleep(0.05)
    process.kill()
    sys.exit('gpmapd did not write its port file in 60 s')


class RandomMessages:
    """Fills any generated message at random, depth-first, within bounds a client can send."""

    FLOATS = [0.0, -0.0, 1.0, -1.0, 1e-300, 1e300, -1e300, math.nan, math.inf, -math.inf,
              3.4e38, 1e-45, 5e-324, 2.0 ** 53, 0.05, 0.5, 10.0, 1e6, 1e9]
    UNSIGNED = [0, 1, 2, 3, 7, 100, 1000, 65536, 2 ** 31 - 1, 2 ** 31, 2 ** 32 - 1, 2 ** 32,
                2 ** 63 - 1, 2 ** 64 - 1]
    STRINGS = ['', 'default', 'a', '../x', '/', 'x' * 1000, '\x00', 'é', 'map1', 'default\n',
               ' ', '*', 'A' * 70000]
    GP_NAMES = ['0.ell', '0.sf2', '1.ell', '1.sf2', 'log_noise_variance', 'x', '']

    def __init__(self, seed, descriptor_module):
        self.random = random.Random(seed)
        self.fd = descriptor_module.FieldDescriptor

    def value(self, field):
        r, fd = self.random, self.fd
        t = field.type
        if t in (fd.TYPE_DOUBLE, fd.TYPE_FLOAT):
            v = r.choice(self.FLOATS) if r.random() < 0.6 else r.uniform(-50, 50)
            if t == fd.TYPE_FLOAT and math.isfinite(v) and abs(v) > 3.4e38:
                v = math.copysign(3.4e38, v)
            return v
        if t in (fd.TYPE_INT32, fd.TYPE_SINT32, fd.TYPE_SFIXED32):
            return r.choice([0, 1, -1, 2 ** 31 - 1, -2 ** 31, 5, 100, -100, 1000])
        if t in (fd.TYPE_INT64, fd.TYPE_SINT64, fd.TYPE_SFIXED64):
            return r.choice([0, 1, -1, 2 ** 63 - 1, -2 ** 63, 5, 100, -100, 10 ** 6])
        if t in (fd.TYPE_UINT32, fd.TYPE_FIXED32):
            return r.choice([u for u in self.UNSIGNED if u < 2 ** 32])
        if t in (fd.TYPE_UINT64, fd.TYPE_FIXED64):
            return r.choice(self.UNSIGNED)
        if t == fd.TYPE_BOOL:
            return r.random() < 0.5
        if t == fd.TYPE_STRING:
            return r.choice(self.STRINGS) if r.random() < 0.7 else 'map%d' % r.randint(0, 30)
        if t == fd.TYPE_BYTES:
            return bytes(r.getrandbits(8) for _ in range(r.randint(0, 100)))
        if t == fd.TYPE_ENUM:
            return r.choice([v.number for v in field.enum_type.values] + [99, -1])
        raise ValueError('unhandled field type %d' % t)

    def fill(self, message, depth=0):
        r, fd = self.random, self.fd
        for field in message.DESCRIPTOR.fields:
            if r.random() < 0.3:
                continue  # left unset
            target = getattr(message, field.name)
            if field.message_type is not None and field.message_type.GetOptions().map_entry:
                for _ in range(r.randint(0, 3)):
                    target[r.choice(self.GP_NAMES)] = r.choice(self.FLOATS)
            elif field.label == fd.LABEL_REPEATED:
                # Up to 200,000 numbers at the top level (about 1.6 MB), fewer deeper down.
                if depth == 0:
                    n = r.choice([0, 1, 2, 5, 100, 1000, 5000, 200000])
                else:
                    n = r.choice([0, 1, 3, 200, 2000]) if depth < 3 else r.randint(0, 3)
                if field.message_type is not None:
                    first = target.add()
                    self.fill(first, depth + 1)
                    for _ in range(min(n, 20000 if depth == 0 else 3) - 1):
                        item = target.add()
                        if r.random() < 0.9:
                            item.CopyFrom(first)
                        else:
                            self.fill(item, depth + 1)
                elif n > 0:
                    pool = [self.value(field) for _ in range(min(n, 50))]
                    target.extend(r.choice(pool) for _ in range(n))
            elif field.message_type is not None:
                if depth < 4:
                    self.fill(target, depth + 1)
            else:
                setattr(message, field.name, self.value(field))
        return message

    def plausible_scan(self, scan):
        """A scan gpmapd takes, so that the map has something in it to answer about."""
        r = self.random
        scan.Clear()
        scan.source_id = 'robot%d' % r.randint(0, 3)
        scan.seq = r.randint(0, 10 ** 6)
        scan.pose.x, scan.pose.y = r.uniform(-20, 20), r.uniform(-20, 20)
        scan.pose.theta = r.uniform(-3, 3)
        scan.angle_min, scan.angle_increment = -1.57, 0.0175
        scan.range_min, scan.range_max = 0.1, 30.0
        scan.ranges.extend(r.uniform(0.5, 10.0) for _ in range(180))


def method_callable(channel, method, response_class, serialize):
    """The grpcio callable of one MapService method, by the kind of its streams."""
    path = '/gpmap.v1.MapService/' + method.name
    if method.client_streaming:
        kind = channel.stream_stream
    elif method.server_streaming:
        kind = channel.unary_stream
    else:
        kind = channel.unary_unary
    return kind(path, request_serializer=serialize,
                response_deserializer=response_class.FromString)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument('gpmapd')
    parser.add_argument('proto_dir')
    parser.add_argument('--calls', type=int, default=300, help='per thread')
    parser.add_argument('--threads', type=int, default=3)
    parser.add_argument('--seed', type=int, default=1)
    arguments = parser.parse_args()

    work = tempfile.mkdtemp(prefix='gpmap_generated_client_test_')
    generate(arguments.proto_dir, work)
    import grpc
    from google.protobuf import descriptor
    from gpmap.v1 import map_service_pb2 as pb

    process, port = start_daemon(arguments.gpmapd, work)
    channel_options = [('grpc.max_send_message_length', 64 << 20),
                       ('grpc.max_receive_message_length', 64 << 20)]
    channel = grpc.insecure_channel('127.0.0.1:' + port, options=channel_options)
    service = pb.DESCRIPTOR.services_by_name['MapService']
    failures, tally, lock = [], {}, threading.Lock()

    def unary(ch, name, response_class):
        return method_callable(ch, service.methods_by_name[name], response_class,
                               lambda x: x.SerializeToString())

    def stats(ch):
        return unary(ch, 'GetStats', pb.Stats)(pb.GetStatsRequest(), timeout=30)

    def client(seed):
        messages = RandomMessages(seed, descriptor)
        r = messages.random
        for i in range(arguments.calls):
            method = r.choice(service.methods)
            request_class = getattr(pb, method.input_type.name)
            response_class = getattr(pb, method.output_type.name)
            garbage = r.random() < 0.05
            if garbage:
                payload = bytes(r.getrandbits(8) for _ in range(r.randint(1, 200)))
                serialize = lambda x: x
            else:
                payload = messages.fill(request_class())
                if hasattr(payload, 'scan') and r.random() < 0.5:
                    messages.plausible_scan(payload.scan)
                if hasattr(payload, 'map_id') and r.random() < 0.6:
                    payload.map_id = r.choice(['', 'default'])
                serialize = lambda x: x.SerializeToString()
            code, details = 'OK', ''
            call = method_callable(channel, method, response_class, serialize)
            try:
                if method.client_streaming:
                    for _ in call(iter([payload] * r.randint(1, 5)), timeout=60):
                        pass
                elif method.server_streaming:
                    # A watch streams until cancelled: its first answers are enough.
                    for received, _ in enumerate(call(payload, timeout=20)):
                        if received >= 50:
                            break
                else:
                    call(payload, timeout=60)
            except grpc.RpcError as error:
                code, details = error.code().name, error.details() or ''
            bad = None
            if code == 'UNKNOWN' or code == 'UNAVAILABLE':
                bad = 'answered %s' % code
            elif code == 'INTERNAL' and not garbage:
                bad = 'answered INTERNAL to a well-formed request'
            elif code == 'INVALID_ARGUMENT' and not details and not garbage:
                bad = 'INVALID_ARGUMENT without a message'
            elif code == 'DEADLINE_EXCEEDED' and method.name != 'WatchMap':
                bad = 'took longer than its deadline'
            with lock:
                tally.setdefault(method.name, {}).setdefault(code, 0)
                tally[method.name][code] += 1
                if bad:
                    failures.append('seed %d call %d %s: %s (%s)' % (seed, i, method.name, bad,
                                                                    details[:200]))

    threads = [threading.Thread(target=client, args=(arguments.seed * 1000 + t,))
               for t in range(arguments.threads)]
    started = time.time()
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for name in sorted(tally):
        print(name, tally[name])
    print('%d calls in %.1f s' % (arguments.calls * arguments.threads, time.time() - started))

    if process.poll() is not None:
        failures.append('gpmapd exited with %d' % process.returncode)
    else:
        # Scans the random calls did not reset away: each answered once it is committed and in
        # the map.
        push = unary(channel, 'PushScan', pb.PushScanResponse)
        known = RandomMessages(arguments.seed, descriptor)
        for seq in range(1, 21):
            request = pb.PushScanRequest()
            known.plausible_scan(request.scan)
            request.scan.source_id, request.scan.seq = 'durability', seq
            try:
                push(request, timeout=60)
            except grpc.RpcError as error:
                failures.append('a plausible scan was refused: %s %s' % (error.code().name,
                                                                        error.details()))
        before = stats(channel)
        print('gpmapd: %d scans, %.0f MB resident' % (before.scans,
                                                      before.resident_memory_bytes / 2 ** 20))
        if before.resident_memory_bytes > 2 << 30:
            failures.append('gpmapd holds %d bytes' % before.resident_memory_bytes)
        # kill -9, and back on the same data directory with every acknowledged scan.
        process.send_signal(signal.SIGKILL)
        process.wait()
        channel.close()
        process, port = start_daemon(arguments.gpmapd, work)
        channel = grpc.insecure_channel('127.0.0.1:' + port, options=channel_options)
        deadline = time.time() + 120
        after = None
        while after is None and time.time() < deadline:
            try:
                after = stats(channel)
            except grpc.RpcError:
                time.sleep(0.2)  # UNAVAILABLE while it replays its store
        if after is None:
            failures.append('gpmapd did not come back after kill -9')
        elif after.scans < before.scans or before.scans < 20:
            failures.append('after kill -9: %d scans, %d before' % (after.scans, before.scans))
        process.send_signal(signal.SIGTERM)
        if process.wait(timeout=60) != 0:
            failures.append('gpmapd exited with %d on SIGTERM' % process.returncode)
    if failures:
        print('FAILED (log: %s):' % os.path.join(work, 'gpmapd.log'))
        for failure in failures[:20]:
            print('  ' + failure)
        if len(failures) > 20:
            print('  ... and %d more' % (len(failures) - 20))
        sys.exit(1)
    shutil.rmtree(work, ignore_errors=True)
    print('OK')


if __name__ == '__main__':
    main()
