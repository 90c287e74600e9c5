// The ingest service over real gRPC on loopback, against a real PostGIS.

#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <set>
#include <thread>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/dynamic_message.h>
#include <grpcpp/generic/generic_stub.h>
#include <gtest/gtest.h>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "clients/uploader/uploader.h"
#include "common/auth/tls.h"
#include "common/auth/token.h"
#include "common/db/test_database.h"
#include "common/submap/codec.h"
#include "common/submap/random_submap.h"
#include "common/util/logging.h"
#include "common/util/sha256.h"
#include "services/ingest/ingest_service.h"

namespace semedge::ingest {
namespace {

using db::testing::TestDatabase;

constexpr char kSecret[] = "test-secret-0123456789";

std::string Blob(const std::string& vehicle, uint64_t seed, double length_m = 300.0) {
  submap::RandomSubmapOptions options;
  options.seed = seed;
  options.vehicle_id = vehicle;
  options.session_id = absl::StrCat(vehicle, "-s");
  options.sequence = static_cast<uint32_t>(seed);
  options.length_m = length_m;
  return *submap::EncodeCompressed(submap::RandomSubmap(options));
}

std::string SubmapId(const std::string& vehicle, uint64_t seed) { return absl::StrCat(vehicle, "-s:", seed); }

class IngestGrpcTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(TestDatabase::Get().Reset().ok());
    conn_ = std::make_unique<db::Connection>(*TestDatabase::Get().Connect());
  }
  void TearDown() override {
    if (server_) server_->Shutdown();
    server_.reset();
    // A test that stopped the database must leave it running.
    if (db::EmbeddedPostgis* pg = TestDatabase::Get().embedded(); pg != nullptr && !pg->running()) {
      ASSERT_TRUE(pg->Restart().ok());
    }
  }

  void StartServer(IngestCore::Options core_options = IngestCore::Options(),
                   IngestServer::Options server_options = IngestServer::Options()) {
    core_ = std::make_unique<IngestCore>(core_options, &pool_, util::NullLogger());
    server_options.listen_address = "127.0.0.1:0";
    server_options.health_check_interval = std::chrono::milliseconds(100);
    server_options.shutdown_grace = std::chrono::seconds(10);
    absl::StatusOr<std::unique_ptr<IngestServer>> server =
        IngestServer::Start(server_options, core_.get(), &pool_, &authority_, util::NullLogger());
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = std::move(*server);
    target_ = absl::StrCat("127.0.0.1:", server_->port());
  }

  std::shared_ptr<grpc::Channel> Channel() { return grpc::CreateChannel(target_, grpc::InsecureChannelCredentials()); }

  uploader::Uploader Client(const std::string& vehicle, uploader::RetryPolicy retry = uploader::RetryPolicy()) {
    uploader::Uploader::Options options;
    options.retry = retry;
    options.chunk_bytes = 16 << 10;
    return uploader::Uploader(Channel(), authority_.Issue(vehicle), options);
  }

  int64_t Count(const std::string& sql) {
    absl::StatusOr<db::Result> result = conn_->Exec(sql);
    EXPECT_TRUE(result.ok()) << result.status();
    return result.ok() ? result->GetInt64(0, 0) : -1;
  }

  // Opens an upload stream by hand, for the tests that misbehave on purpose.
  struct RawUpload {
    grpc::ClientContext context;
    v1::UploadSubmapResponse response;
    std::unique_ptr<grpc::ClientWriter<v1::UploadSubmapRequest>> writer;
  };
  std::unique_ptr<RawUpload> Open(const std::string& token, const std::string& submap_id, const std::string& vehicle,
                                  const std::string& blob, std::chrono::milliseconds timeout = std::chrono::seconds(30)) {
    auto upload = std::make_unique<RawUpload>();
    if (!token.empty()) upload->context.AddMetadata("authorization", "Bearer " + token);
    upload->context.set_deadline(std::chrono::system_clock::now() + timeout);
    stub_ = v1::IngestService::NewStub(Channel());
    upload->writer = stub_->UploadSubmap(&upload->context, &upload->response);
    v1::UploadSubmapRequest header;
    header.mutable_header()->set_submap_id(submap_id);
    header.mutable_header()->set_vehicle_id(vehicle);
    header.mutable_header()->set_content_sha256(util::Sha256Hex(blob));
    header.mutable_header()->set_total_bytes(blob.size());
    upload->writer->Write(header);
    return upload;
  }
  static void SendChunk(RawUpload& upload, std::string_view bytes) {
    v1::UploadSubmapRequest chunk;
    chunk.set_chunk(bytes.data(), bytes.size());
    upload.writer->Write(chunk);
  }

  const auth::TokenAuthority authority_{kSecret};
  db::ConnectionPool pool_{TestDatabase::Get().conninfo(), 16};
  std::unique_ptr<IngestCore> core_;
  std::unique_ptr<IngestServer> server_;
  std::unique_ptr<v1::IngestService::Stub> stub_;
  std::string target_;
  std::unique_ptr<db::Connection> conn_;
};

TEST_F(IngestGrpcTest, AcknowledgedUploadIsStored) {
  StartServer();
  const std::string blob = Blob("car-1", 1);
  absl::StatusOr<uploader::UploadReceipt> receipt = Client("car-1").Upload(SubmapId("car-1", 1), "car-1", blob);
  ASSERT_TRUE(receipt.ok()) << receipt.status();
  EXPECT_FALSE(receipt->response.duplicate());
  EXPECT_EQ(receipt->response.stored_bytes(), blob.size());
  EXPECT_GE(receipt->response.tiles_size(), 1);
  EXPECT_EQ(Count("SELECT count(*) FROM submaps WHERE blob_bytes = " + std::to_string(blob.size())), 1);
  EXPECT_EQ(Count("SELECT count(*) FROM jobs"), receipt->response.tiles_size());

  absl::StatusOr<uploader::UploadReceipt> again = Client("car-1").Upload(SubmapId("car-1", 1), "car-1", blob);
  ASSERT_TRUE(again.ok());
  EXPECT_TRUE(again->response.duplicate());
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), 1);
}

TEST_F(IngestGrpcTest, ConflictingIdIsAlreadyExists) {
  StartServer();
  ASSERT_TRUE(Client("car-1").Upload(SubmapId("car-1", 1), "car-1", Blob("car-1", 1)).ok());
  // Same id, other content.
  const std::string other = Blob("car-1", 1, 200.0);
  v1::UploadSubmapResponse response;
  const grpc::Status status = Client("car-1").UploadOnce(SubmapId("car-1", 1), "car-1", other, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::ALREADY_EXISTS) << status.error_message();
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), 1);
}

TEST_F(IngestGrpcTest, MissingOrForgedTokenIsUnauthenticated) {
  StartServer();
  const std::string blob = Blob("car-1", 1);
  auto no_token = Open("", SubmapId("car-1", 1), "car-1", blob);
  SendChunk(*no_token, blob);
  no_token->writer->WritesDone();
  EXPECT_EQ(no_token->writer->Finish().error_code(), grpc::StatusCode::UNAUTHENTICATED);

  const std::string forged = auth::TokenAuthority("another-secret-0123456").Issue("car-1");
  uploader::Uploader::Options options;
  uploader::Uploader client(Channel(), forged, options);
  v1::UploadSubmapResponse response;
  const grpc::Status status = client.UploadOnce(SubmapId("car-1", 1), "car-1", blob, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), 0);
}

TEST_F(IngestGrpcTest, WritingAsAnotherVehicleIsPermissionDenied) {
  StartServer();
  const std::string blob = Blob("car-2", 1);
  v1::UploadSubmapResponse response;
  // car-1's token, car-2's header and submap.
  grpc::Status status = Client("car-1").UploadOnce(SubmapId("car-2", 1), "car-2", blob, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::PERMISSION_DENIED) << status.error_message();
  // car-1's token and header, but car-2's submap inside.
  status = Client("car-1").UploadOnce(SubmapId("car-2", 1), "car-1", blob, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::PERMISSION_DENIED) << status.error_message();
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), 0);
}

TEST_F(IngestGrpcTest, InvalidSubmapIsInvalidArgumentWithThePath) {
  StartServer();
  submap::RandomSubmapOptions options;
  options.vehicle_id = "car-1";
  submap::Submap submap = submap::RandomSubmap(options);
  submap.keyframes[3].gps->sigma_enu_m.x() = 0.0;
  const std::string blob = *submap::EncodeCompressed(submap);
  v1::UploadSubmapResponse response;
  const grpc::Status status = Client("car-1").UploadOnce(submap.submap_id, "car-1", blob, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_TRUE(absl::StartsWith(status.error_message(), "keyframes[3].gps.sigma_enu_m: 0 is outside")) << status.error_message();
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), 0);
}

TEST_F(IngestGrpcTest, OversizeUploadIsRejectedAndNothingStored) {
  IngestCore::Options core_options;
  core_options.max_upload_bytes = 20000;
  StartServer(core_options);
  const std::string blob = Blob("car-1", 1);
  ASSERT_GT(blob.size(), 20000u);
  v1::UploadSubmapResponse response;
  const grpc::Status status = Client("car-1").UploadOnce(SubmapId("car-1", 1), "car-1", blob, &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_TRUE(absl::StartsWith(status.error_message(), "header.total_bytes: ")) << status.error_message();
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), 0);
}

TEST_F(IngestGrpcTest, TruncatedOrCancelledStreamStoresNothing) {
  StartServer();
  const std::string blob = Blob("car-1", 1);
  auto truncated = Open(authority_.Issue("car-1"), SubmapId("car-1", 1), "car-1", blob);
  SendChunk(*truncated, std::string_view(blob).substr(0, blob.size() / 2));
  truncated->writer->WritesDone();
  const grpc::Status status = truncated->writer->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::DATA_LOSS);
  EXPECT_TRUE(absl::StartsWith(status.error_message(), "header.total_bytes: stream ended after")) << status.error_message();

  auto cancelled = Open(authority_.Issue("car-1"), SubmapId("car-1", 1), "car-1", blob);
  SendChunk(*cancelled, std::string_view(blob).substr(0, blob.size() / 2));
  cancelled->context.TryCancel();
  EXPECT_EQ(cancelled->writer->Finish().error_code(), grpc::StatusCode::CANCELLED);

  auto oversent = Open(authority_.Issue("car-1"), SubmapId("car-1", 1), "car-1", blob);
  SendChunk(*oversent, blob);
  SendChunk(*oversent, "extra");
  oversent->writer->WritesDone();
  EXPECT_EQ(oversent->writer->Finish().error_code(), grpc::StatusCode::DATA_LOSS);

  // The server must not wait for a stream a cancelled client left behind.
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), 0);
  EXPECT_EQ(server_->service().in_flight(), 0);
}

TEST_F(IngestGrpcTest, HashMismatchAndBigChunksAreRejected) {
  StartServer();
  const std::string blob = Blob("car-1", 1);
  std::string corrupt = blob;
  corrupt[100] ^= 1;
  auto mismatch = Open(authority_.Issue("car-1"), SubmapId("car-1", 1), "car-1", blob);
  SendChunk(*mismatch, corrupt);
  mismatch->writer->WritesDone();
  const grpc::Status status = mismatch->writer->Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::DATA_LOSS);
  EXPECT_EQ(status.error_message(), "header.content_sha256: does not match the received bytes");

  const std::string big(2 << 20, 'x');
  auto chunky = Open(authority_.Issue("car-1"), "big", "car-1", big);
  SendChunk(*chunky, big);
  chunky->writer->WritesDone();
  EXPECT_NE(chunky->writer->Finish().error_code(), grpc::StatusCode::OK);
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), 0);
}

TEST_F(IngestGrpcTest, SixteenConcurrentClientsLoseNothing) {
  StartServer();
  constexpr int kClients = 16;
  constexpr int kSubmapsEach = 6;
  std::atomic<int> acknowledged{0};
  std::vector<std::thread> clients;
  for (int c = 0; c < kClients; ++c) {
    clients.emplace_back([&, c] {
      const std::string vehicle = absl::StrCat("car-", c);
      uploader::Uploader client = Client(vehicle);
      for (int i = 0; i < kSubmapsEach; ++i) {
        absl::StatusOr<uploader::UploadReceipt> receipt = client.Upload(SubmapId(vehicle, i), vehicle, Blob(vehicle, i));
        EXPECT_TRUE(receipt.ok()) << receipt.status();
        if (receipt.ok() && !receipt->response.duplicate()) ++acknowledged;
      }
    });
  }
  for (std::thread& client : clients) client.join();
  EXPECT_EQ(acknowledged.load(), kClients * kSubmapsEach);
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), kClients * kSubmapsEach);
  EXPECT_EQ(Count("SELECT count(DISTINCT vehicle_id) FROM submaps"), kClients);
  EXPECT_EQ(Count("SELECT sum(input_count) FROM tiles"), Count("SELECT count(*) FROM submap_tiles"));
  EXPECT_EQ(Count("SELECT count(*) FROM (SELECT 1 FROM jobs WHERE state = 'pending' GROUP BY kind, z, x, y HAVING count(*) > 1) d"), 0);
}

TEST_F(IngestGrpcTest, TooManyUploadsInFlightIsResourceExhausted) {
  IngestServer::Options server_options;
  server_options.service.max_concurrent_uploads = 1;
  StartServer(IngestCore::Options(), server_options);
  const std::string blob = Blob("car-1", 1);
  auto held = Open(authority_.Issue("car-1"), SubmapId("car-1", 1), "car-1", blob);
  SendChunk(*held, std::string_view(blob).substr(0, 100));
  // Wait until the server holds the slot.
  for (int i = 0; i < 100 && server_->service().in_flight() == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  v1::UploadSubmapResponse response;
  const grpc::Status status = Client("car-2").UploadOnce(SubmapId("car-2", 1), "car-2", Blob("car-2", 1), &response);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  SendChunk(*held, std::string_view(blob).substr(100));
  held->writer->WritesDone();
  EXPECT_TRUE(held->writer->Finish().ok());
  EXPECT_TRUE(Client("car-2").Upload(SubmapId("car-2", 1), "car-2", Blob("car-2", 1)).ok());
}

TEST_F(IngestGrpcTest, DeadlineIsHonoured) {
  StartServer();
  const std::string blob = Blob("car-1", 1);
  auto slow = Open(authority_.Issue("car-1"), SubmapId("car-1", 1), "car-1", blob, std::chrono::milliseconds(300));
  SendChunk(*slow, std::string_view(blob).substr(0, 100));
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  SendChunk(*slow, std::string_view(blob).substr(100));
  slow->writer->WritesDone();
  EXPECT_EQ(slow->writer->Finish().error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), 0);
}

TEST_F(IngestGrpcTest, DatabaseRestartDuringUploadsLosesNothingAndDuplicatesNothing) {
  db::EmbeddedPostgis* pg = TestDatabase::Get().embedded();
  if (pg == nullptr) GTEST_SKIP() << "SEMEDGE_DB_URL points at an external database, which this test cannot restart";
  StartServer();
  constexpr int kClients = 4;
  constexpr int kSubmapsEach = 25;
  std::mutex mutex;
  std::set<std::string> acknowledged;
  std::atomic<int> failures{0};
  std::vector<std::thread> clients;
  for (int c = 0; c < kClients; ++c) {
    clients.emplace_back([&, c] {
      const std::string vehicle = absl::StrCat("car-", c);
      uploader::RetryPolicy retry;
      retry.max_attempts = 60;
      retry.max_backoff = std::chrono::milliseconds(500);
      uploader::Uploader client = Client(vehicle, retry);
      for (int i = 0; i < kSubmapsEach; ++i) {
        absl::StatusOr<uploader::UploadReceipt> receipt = client.Upload(SubmapId(vehicle, i), vehicle, Blob(vehicle, i, 100.0));
        if (receipt.ok()) {
          std::lock_guard<std::mutex> lock(mutex);
          acknowledged.insert(SubmapId(vehicle, i));
        } else {
          ++failures;
        }
      }
    });
  }
  // Stop the database while uploads run, keep it down a while, start it again.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  ASSERT_TRUE(pg->Stop(/*fast=*/true).ok());
  v1::UploadSubmapResponse response;
  const grpc::Status while_down = Client("car-9").UploadOnce(SubmapId("car-9", 1), "car-9", Blob("car-9", 1), &response);
  EXPECT_EQ(while_down.error_code(), grpc::StatusCode::UNAVAILABLE) << while_down.error_message();
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  ASSERT_TRUE(pg->Restart().ok());
  for (std::thread& client : clients) client.join();

  conn_ = std::make_unique<db::Connection>(*TestDatabase::Get().Connect());
  EXPECT_EQ(failures.load(), 0);
  EXPECT_EQ(acknowledged.size(), static_cast<size_t>(kClients * kSubmapsEach));
  for (const std::string& id : acknowledged) {
    EXPECT_EQ(Count("SELECT count(*) FROM submaps WHERE submap_id = '" + id + "'"), 1) << id;
  }
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), static_cast<int64_t>(acknowledged.size()));
  EXPECT_EQ(Count("SELECT sum(input_count) FROM tiles"), Count("SELECT count(*) FROM submap_tiles"));
}

TEST_F(IngestGrpcTest, HealthFollowsTheDatabase) {
  db::EmbeddedPostgis* pg = TestDatabase::Get().embedded();
  if (pg == nullptr) GTEST_SKIP() << "SEMEDGE_DB_URL points at an external database, which this test cannot stop";
  StartServer();
  auto channel = Channel();
  EXPECT_TRUE(uploader::CheckHealth(channel, "", std::chrono::seconds(2)).ok());
  EXPECT_TRUE(uploader::CheckHealth(channel, "semedge.v1.IngestService", std::chrono::seconds(2)).ok());
  ASSERT_TRUE(pg->Stop().ok());
  bool went_down = false;
  for (int i = 0; i < 100 && !went_down; ++i) {
    went_down = !uploader::CheckHealth(channel, "", std::chrono::seconds(2)).ok();
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(went_down);
  ASSERT_TRUE(pg->Restart().ok());
  bool came_back = false;
  for (int i = 0; i < 100 && !came_back; ++i) {
    came_back = uploader::CheckHealth(channel, "", std::chrono::seconds(2)).ok();
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(came_back);
  // And uploads work again without restarting the service.
  EXPECT_TRUE(Client("car-1").Upload(SubmapId("car-1", 1), "car-1", Blob("car-1", 1)).ok());
}

TEST_F(IngestGrpcTest, ReflectionListsTheService) {
  StartServer();
  const google::protobuf::DescriptorPool* pool = google::protobuf::DescriptorPool::generated_pool();
  const google::protobuf::Descriptor* request_type =
      pool->FindMessageTypeByName("grpc.reflection.v1alpha.ServerReflectionRequest");
  const google::protobuf::Descriptor* response_type =
      pool->FindMessageTypeByName("grpc.reflection.v1alpha.ServerReflectionResponse");
  ASSERT_NE(request_type, nullptr);
  ASSERT_NE(response_type, nullptr);
  google::protobuf::DynamicMessageFactory factory(pool);
  std::unique_ptr<google::protobuf::Message> request(factory.GetPrototype(request_type)->New());
  request->GetReflection()->SetString(request.get(), request_type->FindFieldByName("list_services"), "");
  std::string request_bytes;
  request->SerializeToString(&request_bytes);

  grpc::GenericStub stub(Channel());
  grpc::CompletionQueue queue;
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  auto call = stub.PrepareCall(&context, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &queue);
  void* tag;
  bool ok;
  auto await = [&](intptr_t expected) {
    ASSERT_TRUE(queue.Next(&tag, &ok));
    ASSERT_EQ(reinterpret_cast<intptr_t>(tag), expected);
  };
  call->StartCall(reinterpret_cast<void*>(1));
  await(1);
  grpc::Slice slice(request_bytes);
  grpc::ByteBuffer outgoing(&slice, 1);
  call->Write(outgoing, reinterpret_cast<void*>(2));
  await(2);
  grpc::ByteBuffer incoming;
  call->Read(&incoming, reinterpret_cast<void*>(3));
  await(3);
  ASSERT_TRUE(ok);
  call->WritesDone(reinterpret_cast<void*>(4));
  await(4);
  grpc::Status status;
  call->Finish(&status, reinterpret_cast<void*>(5));
  await(5);
  EXPECT_TRUE(status.ok()) << status.error_message();

  std::vector<grpc::Slice> slices;
  ASSERT_TRUE(incoming.Dump(&slices).ok());
  std::string response_bytes;
  for (const grpc::Slice& s : slices) response_bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  std::unique_ptr<google::protobuf::Message> response(factory.GetPrototype(response_type)->New());
  ASSERT_TRUE(response->ParseFromString(response_bytes));
  EXPECT_TRUE(absl::StrContains(response->DebugString(), "semedge.v1.IngestService")) << response->DebugString();
  EXPECT_TRUE(absl::StrContains(response->DebugString(), "grpc.health.v1.Health")) << response->DebugString();
}

TEST_F(IngestGrpcTest, GracefulShutdownLetsInFlightUploadsFinish) {
  StartServer();
  auto channel = Channel();
  const std::string blob = Blob("car-1", 1);
  auto in_flight = Open(authority_.Issue("car-1"), SubmapId("car-1", 1), "car-1", blob);
  SendChunk(*in_flight, std::string_view(blob).substr(0, 100));
  for (int i = 0; i < 100 && server_->service().in_flight() == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::thread stopper([this] { server_->Shutdown(); });
  // Health goes NOT_SERVING at once, while the upload is still open.
  bool not_serving = false;
  for (int i = 0; i < 100 && !not_serving; ++i) {
    const absl::Status health = uploader::CheckHealth(channel, "", std::chrono::milliseconds(500));
    not_serving = absl::StrContains(health.message(), "NOT_SERVING") || health.code() == absl::StatusCode::kUnavailable;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_TRUE(not_serving);
  SendChunk(*in_flight, std::string_view(blob).substr(100));
  in_flight->writer->WritesDone();
  const grpc::Status status = in_flight->writer->Finish();
  EXPECT_TRUE(status.ok()) << status.error_message();
  stopper.join();
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), 1);
}

TEST_F(IngestGrpcTest, PerVehicleRateLimitIsResourceExhaustedWithTheWait) {
  IngestServer::Options server_options;
  server_options.service.rate_limit.rate_per_s = 1.0;
  server_options.service.rate_limit.burst = 2.0;
  StartServer(IngestCore::Options(), server_options);
  uploader::Uploader car1 = Client("car-1");
  v1::UploadSubmapResponse response;
  std::chrono::milliseconds retry_after(0);
  ASSERT_TRUE(car1.UploadOnce(SubmapId("car-1", 1), "car-1", Blob("car-1", 1), &response, &retry_after).ok());
  ASSERT_TRUE(car1.UploadOnce(SubmapId("car-1", 2), "car-1", Blob("car-1", 2), &response, &retry_after).ok());
  const grpc::Status limited = car1.UploadOnce(SubmapId("car-1", 3), "car-1", Blob("car-1", 3), &response, &retry_after);
  EXPECT_EQ(limited.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_TRUE(absl::StartsWith(limited.error_message(), "vehicle_id: 'car-1' is over its rate")) << limited.error_message();
  EXPECT_GT(retry_after.count(), 0);
  EXPECT_LE(retry_after.count(), 1000);
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), 2);

  // Another vehicle is not held back by the first.
  EXPECT_TRUE(Client("car-2").UploadOnce(SubmapId("car-2", 1), "car-2", Blob("car-2", 1), &response).ok());

  // A retrying client waits as told and gets through.
  uploader::RetryPolicy retry;
  retry.initial_backoff = std::chrono::milliseconds(1);
  absl::StatusOr<uploader::UploadReceipt> receipt =
      Client("car-1", retry).Upload(SubmapId("car-1", 3), "car-1", Blob("car-1", 3));
  ASSERT_TRUE(receipt.ok()) << receipt.status();
  EXPECT_GE(receipt->attempts, 1);
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), 4);
}

// A certificate authority and a server certificate for localhost and 127.0.0.1, made with the
// openssl command line in a temporary directory.
class TestCertificates {
 public:
  TestCertificates() : dir_(std::filesystem::temp_directory_path() / absl::StrCat("semedge-tls-", getpid())) {
    std::filesystem::create_directories(dir_);
    const std::string d = dir_.string();
    const std::string script = absl::StrCat(
        "set -e; cd '", d, "'; ",
        "openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 2 -subj /CN=semedge-test-ca"
        " -keyout ca.key -out ca.crt; ",
        "openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 2 -subj /CN=other-ca"
        " -keyout other.key -out other.crt; ",
        "openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -subj /CN=localhost"
        " -keyout server.key -out server.csr; ",
        "printf 'subjectAltName=DNS:localhost,IP:127.0.0.1\\n' > san.ext; ",
        "openssl x509 -req -in server.csr -CA ca.crt -CAkey ca.key -CAcreateserial -days 2 -extfile san.ext"
        " -out server.crt");
    ok_ = std::system(absl::StrCat("sh -c \"", script, "\" >/dev/null 2>&1").c_str()) == 0;
  }
  ~TestCertificates() { std::filesystem::remove_all(dir_); }
  bool ok() const { return ok_; }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

 private:
  std::filesystem::path dir_;
  bool ok_ = false;
};

TEST_F(IngestGrpcTest, TlsUploadsNeedTheRightAuthority) {
  const TestCertificates certificates;
  ASSERT_TRUE(certificates.ok()) << "openssl could not make the test certificates";
  absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> server_credentials =
      auth::TlsServerCredentials(certificates.Path("server.crt"), certificates.Path("server.key"));
  ASSERT_TRUE(server_credentials.ok()) << server_credentials.status();
  IngestServer::Options server_options;
  server_options.credentials = *server_credentials;
  StartServer(IngestCore::Options(), server_options);

  auto upload_with = [&](std::shared_ptr<grpc::ChannelCredentials> credentials, uint64_t seed) {
    grpc::ChannelArguments args;
    args.SetSslTargetNameOverride("localhost");
    uploader::Uploader::Options options;
    options.attempt_timeout = std::chrono::seconds(5);
    uploader::Uploader client(grpc::CreateCustomChannel(target_, credentials, args), authority_.Issue("car-1"), options);
    v1::UploadSubmapResponse response;
    return client.UploadOnce(SubmapId("car-1", seed), "car-1", Blob("car-1", seed), &response);
  };
  absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> trusted = auth::TlsChannelCredentials(certificates.Path("ca.crt"));
  ASSERT_TRUE(trusted.ok()) << trusted.status();
  const grpc::Status ok = upload_with(*trusted, 1);
  EXPECT_TRUE(ok.ok()) << ok.error_message();

  absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> other = auth::TlsChannelCredentials(certificates.Path("other.crt"));
  ASSERT_TRUE(other.ok());
  EXPECT_EQ(upload_with(*other, 2).error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(upload_with(grpc::InsecureChannelCredentials(), 3).error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(Count("SELECT count(*) FROM submaps"), 1);

  // A file that is no certificate is named in the error.
  absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> wrong =
      auth::TlsServerCredentials(certificates.Path("san.ext"), certificates.Path("server.key"));
  EXPECT_EQ(wrong.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(absl::StrContains(wrong.status().message(), "san.ext")) << wrong.status();
}

}  // namespace
}  // namespace semedge::ingest
